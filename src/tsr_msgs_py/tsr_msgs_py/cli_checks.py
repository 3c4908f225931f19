"""Input checks of the command-line tools (`tsr-bag`, `tsr-report`), done before any work starts.

Every bad input gives one line on stderr naming it, and exit code 2 (EXIT_USAGE); no traceback.
Pure Python, no ROS.
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
from pathlib import Path

EXIT_USAGE = 2


class UsageError(Exception):
    """A bad command-line input; the message names it."""


class OneLineParser(argparse.ArgumentParser):
    """argparse, but an error is a single stderr line `prog: error: ...` (no usage block), exit 2."""

    def error(self, message):
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message}\n")


def fail(prog: str, message: str) -> int:
    """Print the one-line usage error and return the exit code."""
    print(f"{prog}: error: {' '.join(str(message).split())}", file=sys.stderr, flush=True)
    return EXIT_USAGE


def number(kind=float, lo: float | None = None, hi: float | None = None, lo_open: bool = False, what: str = ""):
    """argparse `type=`: a finite number of `kind` within [lo, hi] (lo excluded when lo_open)."""

    def parse(text: str):
        try:
            v = kind(text)
        except (TypeError, ValueError):
            raise argparse.ArgumentTypeError(f"{text!r} is not {'an integer' if kind is int else 'a number'}") from None
        if isinstance(v, float) and not math.isfinite(v):
            raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
        if lo is not None and (v < lo or (lo_open and v == lo)):
            raise argparse.ArgumentTypeError(f"{text} must be {'>' if lo_open else '>='} {lo:g}{what}")
        if hi is not None and v > hi:
            raise argparse.ArgumentTypeError(f"{text} must be <= {hi:g}{what}")
        return v

    parse.__name__ = kind.__name__  # argparse names the type in its messages
    return parse


def _nearest_existing(p: Path) -> Path:
    p = Path(os.path.abspath(p))
    while not p.exists():
        p = p.parent
    return p


def _probe_writable(directory: Path, label: str, target: Path) -> None:
    try:
        fd, name = tempfile.mkstemp(prefix=".tsr_write_probe_", dir=directory)
    except OSError as exc:
        raise UsageError(f"{label} {target}: cannot write in {directory} ({exc.strerror or exc})") from None
    os.close(fd)
    os.unlink(name)


def check_bag(path, label: str = "bag") -> Path:
    """An existing, readable MCAP file (magic checked)."""
    from .bag_reader import check_bag_file
    from .bag_schema import BagError

    try:
        return check_bag_file(path)
    except BagError as exc:
        raise UsageError(str(exc)) from None


def check_out_file(path, label: str = "--out") -> Path:
    """A file path that can be created (or overwritten): not a directory, its parent a writable directory."""
    p = Path(path)
    if p.is_dir():
        raise UsageError(f"{label} {p}: is a directory")
    anc = _nearest_existing(p.parent if str(p.parent) else Path("."))
    if not anc.is_dir():
        raise UsageError(f"{label} {p}: {anc} is not a directory")
    if p.exists() and not os.access(p, os.W_OK):
        raise UsageError(f"{label} {p}: not writable")
    _probe_writable(anc, label, p)
    return p


def check_out_dir(path, label: str = "--out") -> Path:
    """A directory that exists and is writable, or can be created."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise UsageError(f"{label} {p}: exists and is not a directory")
    anc = _nearest_existing(p)
    if not anc.is_dir():
        raise UsageError(f"{label} {p}: {anc} is not a directory")
    _probe_writable(anc, label, p)
    return p


__all__ = ["EXIT_USAGE", "UsageError", "OneLineParser", "fail", "number", "check_bag", "check_out_file",
           "check_out_dir"]
