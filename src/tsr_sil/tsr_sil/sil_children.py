"""Child node processes of `tsr-sil --processes`: started tied to the runner's life, watched, stopped.

Each child starts through a tiny shim that sets PR_SET_PDEATHSIG = SIGTERM and then execs the node's
`ros2 run` executable (the setting survives exec), so the kernel stops the child when the runner
dies, even by kill -9: no orphans poisoning the next run on the domain. (The shim is a fresh
single-threaded process; no preexec_fn in the multi-threaded runner.) The runner polls every child
between spins: a child that exits early fails the run at once, naming the node and its exit status.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

_PR_SET_PDEATHSIG = 1


class ChildDied(RuntimeError):
    """A node process ended while the run needed it."""


# argv: parent pid, executable, args...; exits at once if the parent is already gone
_SHIM = ("import ctypes, os, signal, sys\n"
         f"ctypes.CDLL(None).prctl({_PR_SET_PDEATHSIG}, int(signal.SIGTERM), 0, 0, 0)\n"
         "if os.getppid() != int(sys.argv[1]):\n"
         "    sys.exit(0)\n"
         "os.execv(sys.argv[2], sys.argv[2:])\n")


def exit_reason(code: int) -> str:
    if code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exit status {code}"


def executable(package: str, name: str) -> str:
    from ament_index_python.packages import get_package_prefix
    return str(Path(get_package_prefix(package)) / "lib" / package / name)


class Children:
    """The node processes of one run, by name. quiet: a child's stderr goes to a temporary file (not the
    terminal), whose last line is quoted when the child ends early (its one-line refusal)."""

    def __init__(self):
        self.procs: dict[str, subprocess.Popen] = {}
        self.logs: dict[str, object] = {}  # name -> temporary file holding the child's stderr (quiet)

    def start(self, name: str, argv: list[str], quiet: bool) -> None:
        shim = [sys.executable, "-S", "-c", _SHIM, str(os.getpid())]
        stderr = None
        if quiet:
            import tempfile
            stderr = self.logs[name] = tempfile.TemporaryFile()  # unlinked: nothing left behind
        self.procs[name] = subprocess.Popen([*shim, *argv], stdout=subprocess.DEVNULL, stderr=stderr)

    def last_line(self, name: str, max_bytes: int = 4096) -> str:
        """The last non-empty stderr line of a quiet child, or ""."""
        f = self.logs.get(name)
        if f is None:
            return ""
        try:
            f.seek(0, os.SEEK_END)
            f.seek(max(0, f.tell() - max_bytes))
            lines = [line.strip() for line in f.read().decode(errors="replace").splitlines() if line.strip()]
        except OSError:
            return ""
        return lines[-1] if lines else ""

    def check(self) -> None:
        """Raise ChildDied if any child has ended."""
        for name, proc in self.procs.items():
            code = proc.poll()
            if code is not None:
                said = self.last_line(name)
                raise ChildDied(f"{name} (pid {proc.pid}) ended during the run: {exit_reason(code)}"
                                + (f" ({said})" if said else ""))

    def stop(self, timeout_s: float = 10.0) -> None:
        for proc in self.procs.values():
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
        for proc in self.procs.values():
            try:
                proc.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=timeout_s)
        for f in self.logs.values():
            f.close()
        self.logs.clear()
