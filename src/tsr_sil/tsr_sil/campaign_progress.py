"""Live estimate of a campaign: captured / missed / failed, the capture rate with its Wilson 95 % interval,
runs/s, on stderr (also with --json: stdout then holds only the summary).

Captured = status ok and final error <= the capture tolerance (the report's definition); failed = the run
raised; missed = every other finished run. The stopping rule (--stop-when-ci W) uses the interval over the
longest finished prefix of run ids 0..k-1, so the order in which runs finish (a miss may take longer than a
capture) cannot bias the estimate it stops on.
"""
from __future__ import annotations

import math
import sys
import time

from .campaign_stats import wilson_interval

UNKNOWN, CAPTURED, MISSED, FAILED = 0, 1, 2, 3
MIN_RUNS_TO_STOP = 30  # a stopping rule on fewer runs would stop on the interval's small-sample behaviour


class Tally:
    """Outcome per run id (one byte each: 10 MB for 10^7 runs) and the counts."""

    def __init__(self, tolerance_m: float, truncated: bool, runs: int):
        self.tol = tolerance_m
        self.metric = "final_error_C_plan_m" if truncated else "final_error_C_m"
        self.outcome = bytearray(runs)
        self.counts = {CAPTURED: 0, MISSED: 0, FAILED: 0}
        self.prefix = 0  # runs 0..prefix-1 are all finished
        self.prefix_counts = {CAPTURED: 0, MISSED: 0, FAILED: 0}

    def classify(self, status, err) -> int:
        if status == "failed":
            return FAILED
        ok = status == "ok" and err is not None and math.isfinite(err) and err <= self.tol
        return CAPTURED if ok else MISSED

    def set(self, run_id: int, kind: int) -> None:
        old = self.outcome[run_id]
        if old:
            self.counts[old] -= 1
            if run_id < self.prefix:
                self.prefix_counts[old] -= 1
                self.prefix_counts[kind] += 1
        self.outcome[run_id] = kind
        self.counts[kind] += 1
        while self.prefix < len(self.outcome) and self.outcome[self.prefix]:
            self.prefix_counts[self.outcome[self.prefix]] += 1
            self.prefix += 1

    def add(self, row: dict) -> None:
        self.set(int(row["run_id"]), self.classify(row["status"], row.get(self.metric)))

    def add_table_rows(self, tables) -> None:
        """Rows already in the store (a resumed campaign), in write order (the latest row of a run counts)."""
        for t in tables:
            err = t.column(self.metric).to_pylist() if self.metric in t.column_names else [None] * t.num_rows
            for rid, st, e in zip(t.column("run_id").to_pylist(), t.column("status").to_pylist(), err):
                self.set(int(rid), self.classify(st, e))

    @property
    def n(self) -> int:
        return sum(self.counts.values())

    def rate(self, prefix: bool = False) -> tuple[float, float, float]:
        c = self.prefix_counts if prefix else self.counts
        n = sum(c.values())
        lo, hi = wilson_interval(c[CAPTURED], n)
        return (c[CAPTURED] / n if n else math.nan), lo, hi

    def prefix_ci_width(self) -> float:
        if self.prefix < MIN_RUNS_TO_STOP:
            return math.inf
        _, lo, hi = self.rate(prefix=True)
        return hi - lo

    def summary(self) -> dict:
        p, lo, hi = self.rate()
        pp, plo, phi = self.rate(prefix=True)
        return {"captured": self.counts[CAPTURED], "missed": self.counts[MISSED], "failed": self.counts[FAILED],
                "capture_rate": p, "wilson95": [lo, hi], "prefix_runs": self.prefix, "prefix_capture_rate": pp,
                "prefix_wilson95": [plo, phi]}


class Progress:
    def __init__(self, total: int, tally: Tally, quiet: bool, n_before: int = 0):
        self.total, self.tally, self.quiet = total, tally, quiet
        self.n_before = n_before
        self.t0 = time.monotonic()
        self._last = 0.0
        self._tty = sys.stderr.isatty()
        self.new = 0

    def line(self) -> str:
        t = self.tally
        el = time.monotonic() - self.t0
        rate = self.new / el if el > 0 else 0.0
        left = self.total - self.n_before - self.new
        eta = left / rate if rate > 0 else math.inf
        p, lo, hi = t.rate()
        est = (f"capture {p * 100:.1f} % (Wilson 95 % {lo * 100:.1f}-{hi * 100:.1f} %)" if t.n else "capture ?")
        return (f"[tsr-campaign] {self.n_before + self.new}/{self.total} runs: {t.counts[CAPTURED]} captured, "
                f"{t.counts[MISSED]} missed, {t.counts[FAILED]} failed; {est}; {rate:.2f} runs/s, ETA "
                + (f"{eta:.0f} s" if math.isfinite(eta) else "?"))

    def update(self, force: bool = False) -> None:
        if not force:
            self.new += 1
        if self.quiet:
            return
        now = time.monotonic()
        if not force and now - self._last < (0.25 if self._tty else 2.0):
            return
        self._last = now
        print(("\r" + self.line()) if self._tty else self.line(), end="" if self._tty else "\n", file=sys.stderr,
              flush=True)

    def close(self) -> None:
        self.update(force=True)
        if self._tty and not self.quiet:
            print(file=sys.stderr)
