"""The results store of a campaign: DIR/results.parquet/ (Parquet parts) and DIR/journal.jsonl (rows not yet in
a part), the Arrow schema of a row, and reading the results back.
"""
from __future__ import annotations

import json
import os
import time
from pathlib import Path

from .campaign_dispersions import QUANTITIES, CampaignError

SCHEMA_VERSION = 2  # 2: plan_hash and code_version columns
RESULTS_DIR = "results.parquet"
METRIC_COLUMNS = ("final_error_C_m", "final_error_B_m", "final_error_C_plan_m", "fuel_F_Bx", "fuel_F_Bz", "fuel_F_M",
                  "fuel_total", "J", "sat_l_ddot0", "sat_F_Bx", "sat_F_Bz", "sat_F_M", "max_error_l",
                  "max_error_theta", "max_error_phi", "max_position_error_C_m", "min_tension_N", "slack_percent",
                  "sim_time_s")
INT_COLUMNS = ("run_id", "seed", "steps", "dropped_commands")
STR_COLUMNS = ("status", "reason")
NONIDENTITY_COLUMNS = ("wall_s", "cpu_s", "worker")  # excluded from reproducibility comparisons


def arrow_schema(c):
    import pyarrow as pa

    fields = [pa.field("run_id", pa.int64()), pa.field("seed", pa.int64()), pa.field("status", pa.string()),
              pa.field("reason", pa.string())]
    for name in [d.name for d in c.dispersions] + list(getattr(c, "sweep_names", ())):
        q = QUANTITIES[name]
        typ = pa.string() if q.choices is not None else (pa.int64() if q.integer else pa.float64())
        fields.append(pa.field(f"d_{name}", typ))
    fields += [pa.field(k, pa.float64()) for k in METRIC_COLUMNS]
    fields += [pa.field("steps", pa.int64()), pa.field("dropped_commands", pa.int64()),
               pa.field("plan_hash", pa.string()), pa.field("code_version", pa.string()),
               pa.field("wall_s", pa.float64()), pa.field("cpu_s", pa.float64()), pa.field("worker", pa.string())]
    meta = {"tsr_campaign": json.dumps({"schema": SCHEMA_VERSION, "name": c.name, "seed": c.seed,
                                        "capture_tolerance_m": c.capture_tolerance_m, "end_time_s": c.end_time_s,
                                        "dispersions": {d.name: d.describe() for d in c.dispersions},
                                        "dispersion_specs": {d.name: {"dist": d.dist, "a": d.a, "b": d.b,
                                                                      "c": d.c} for d in c.dispersions},
                                        "runs_per_point": getattr(c, "runs_per_point", 0),
                                        "sweep": list(getattr(c, "sweep_names", ())),
                                        "plant_model": c.plant_model, "controller": c.controller})}
    return pa.schema(fields, metadata=meta)


STATUSES = ("ok", "failed", "diverged")
REQUIRED = {"run_id": "int64", "status": "string"}


class StoreLocked(CampaignError):
    """Another tsr-campaign holds --out."""


class OutLock:
    """An exclusive lock on a campaign's output directory (DIR/.lock, flock: released when the process dies), so
    a second tsr-campaign on the same --out is refused instead of flying every run again."""

    def __init__(self, out: Path):
        self.path = Path(out) / ".lock"
        self._fh = None

    def __enter__(self) -> "OutLock":
        import fcntl

        fh = open(self.path, "a+")
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            fh.seek(0)
            holder = fh.read().strip() or "?"
            fh.close()
            raise StoreLocked(f"{self.path.parent} is in use by another tsr-campaign (pid {holder}); "
                              "wait for it or use another --out") from None
        fh.seek(0)
        fh.truncate()
        fh.write(str(os.getpid()))
        fh.flush()
        self._fh = fh
        return self

    def __exit__(self, *exc) -> None:
        if self._fh is not None:
            self._fh.close()  # closing releases the flock
            self._fh = None


def check_part(table, reference=None) -> str | None:
    """Why a Parquet part is not a results part (None: it is): required columns and, given a reference schema,
    the same columns and types."""
    for name, typ in REQUIRED.items():
        if name not in table.schema.names:
            return f"no {name} column"
        if str(table.schema.field(name).type) != typ:
            return f"{name} is {table.schema.field(name).type}, not {typ}"
    if reference is not None:
        ref = [(f.name, str(f.type)) for f in reference]
        got = [(f.name, str(f.type)) for f in table.schema]
        if ref != got:
            diff = sorted(set(ref) ^ set(got))[:3]
            return f"columns differ from the campaign's ({', '.join(f'{n}:{t}' for n, t in diff)}...)"
    return None


def _read_part(p: Path, reference=None):
    """(table, None) or (None, reason)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    try:
        table = pq.read_table(p)
    except (OSError, pa.ArrowException, ValueError) as exc:
        return None, f"{type(exc).__name__}: {' '.join(str(exc).split())[:80]}"
    why = check_part(table, reference)
    return (None, why) if why else (table, None)


def _in_range(table, runs: int | None):
    """(rows with 0 <= run_id < runs, number dropped)."""
    import pyarrow.compute as pc

    if runs is None:
        return table, 0
    ids = table.column("run_id")
    keep = pc.and_(pc.greater_equal(ids, 0), pc.less(ids, runs))
    kept = table.filter(pc.fill_null(keep, False))
    return kept, table.num_rows - kept.num_rows


class ResultStore:
    """DIR/results.parquet/: one Parquet part per flush, each written to a temporary name and renamed, so a
    killed campaign leaves only complete parts. A part that cannot be read or is not this campaign's, a journal
    line that is not a row of it, and a run id outside 0..runs-1 are named in `problems` and left out: those
    runs are not finished, so --resume flies them again."""

    def __init__(self, out: Path, schema, runs: int | None = None):
        self.dir = Path(out) / RESULTS_DIR
        self.schema = schema
        self.runs = runs
        self._seq = 0
        self._journal_fh = None
        self.problems: list[str] = []

    def _problem(self, text: str) -> None:
        if text not in self.problems:
            self.problems.append(text)

    @property
    def journal(self) -> Path:
        """Rows finished since the last part, one JSON line each (a line cut by a kill is ignored)."""
        return self.dir.parent / "journal.jsonl"

    def parts(self) -> list[Path]:
        return sorted(self.dir.glob("part-*.parquet")) if self.dir.is_dir() else []

    def _row_problem(self, row) -> str | None:
        import pyarrow as pa

        if not isinstance(row, dict):
            return "not an object"
        rid = row.get("run_id")
        if isinstance(rid, bool) or not isinstance(rid, int):
            return f"run_id {str(rid)[:20]!r} is not an integer"
        if self.runs is not None and not 0 <= rid < self.runs:
            return f"run_id {rid} outside 0..{self.runs - 1}"
        if row.get("status") not in STATUSES:
            return f"status {str(row.get('status'))[:20]!r} not in {list(STATUSES)}"
        if self.schema is not None:
            try:
                pa.Table.from_pylist([{f.name: row.get(f.name) for f in self.schema}], schema=self.schema)
            except (pa.ArrowException, TypeError, ValueError, OverflowError) as exc:
                return f"does not fit the campaign's columns ({' '.join(str(exc).split())[:60]})"
        return None

    def journal_rows(self) -> list[dict]:
        """The journal's valid rows; bad complete lines named in `problems` (a cut last line is a kill's)."""
        rows, bad = [], []
        try:
            text = self.journal.read_text(errors="replace")
        except OSError:
            return rows
        lines = text.split("\n")
        for n, line in enumerate(lines, 1):
            if not line.strip():
                continue
            try:
                row = json.loads(line)
            except ValueError:
                if n < len(lines):  # a complete line that is not JSON (the cut last one is expected)
                    bad.append(f"line {n}: not JSON")
                continue
            why = self._row_problem(row)
            if why:
                bad.append(f"line {n}: {why}")
            else:
                rows.append(row)
        if bad:
            self._problem(f"{self.journal.name}: {len(bad)} bad line(s) ignored ({'; '.join(bad[:6])}"
                                 f"{'; ...' if len(bad) > 6 else ''})")
        return rows

    def tables(self) -> list:
        """The valid parts as Arrow tables (in write order), run ids in range; the others named in problems."""
        out = []
        reference = self.schema
        for p in self.parts():
            table, why = _read_part(p, reference)
            if table is None:
                self._problem(f"{p.name}: {why}")
                continue
            reference = reference or table.schema
            table, dropped = _in_range(table, self.runs)
            if dropped:
                self._problem(f"{p.name}: {dropped} row(s) with a run_id outside 0..{self.runs - 1} ignored")
            out.append(table)
        return out

    def bad_parts(self) -> list[tuple[Path, str]]:
        bad, reference = [], self.schema
        for p in self.parts():
            table, why = _read_part(p, reference)
            if table is None:
                bad.append((p, why))
            else:
                reference = reference or table.schema
        return bad

    def quarantine(self) -> list[str]:
        """Move the parts that are not results of this campaign to DIR/quarantine/ (kept, never read again);
        returns one description per part."""
        moved = []
        for p, why in self.bad_parts():
            q = self.dir.parent / "quarantine"
            q.mkdir(exist_ok=True)
            os.replace(p, q / p.name)
            moved.append(f"{p.name} ({why})")
        return moved

    def finished(self) -> dict[int, str]:
        """Run id -> status of its latest row (a re-run row supersedes an earlier one)."""
        done: dict[int, str] = {}
        for t in self.tables():
            for rid, st in zip(t.column("run_id").to_pylist(), t.column("status").to_pylist()):
                done[int(rid)] = st
        for r in self.journal_rows():
            done[int(r["run_id"])] = r["status"]
        return done

    def finished_ids(self, retry_failed: bool = False) -> set[int]:
        """Run ids with a row (with retry_failed: a row that is not 'failed')."""
        return {i for i, st in self.finished().items() if not (retry_failed and st == "failed")}

    def record(self, row: dict) -> None:
        """Persist one finished row at once (journal line, flushed to the OS)."""
        self.dir.parent.mkdir(parents=True, exist_ok=True)
        if self._journal_fh is None:
            self._journal_fh = open(self.journal, "a")
        self._journal_fh.write(json.dumps({f.name: row.get(f.name) for f in self.schema}) + "\n")
        self._journal_fh.flush()

    def flush(self) -> None:
        """Move the journal's rows into a Parquet part (then empty the journal)."""
        rows = self.journal_rows()
        if rows:
            self.append(rows)
        if self._journal_fh is not None:
            self._journal_fh.close()
            self._journal_fh = None
        if self.journal.exists():
            self.journal.unlink()

    def append(self, rows: list[dict]) -> None:
        import pyarrow as pa
        import pyarrow.parquet as pq

        if not rows:
            return
        self.dir.mkdir(parents=True, exist_ok=True)
        table = pa.Table.from_pylist([{f.name: r.get(f.name) for f in self.schema} for r in rows], schema=self.schema)
        while True:
            path = self.dir / f"part-{time.time_ns():020d}-{os.getpid()}-{self._seq:05d}.parquet"
            self._seq += 1
            if not path.exists():
                break
        tmp = self.dir / ("." + path.name + ".tmp")
        pq.write_table(table, tmp)
        os.replace(tmp, path)

    def compact(self) -> None:
        """Merge the valid parts into one, sorted by run id, the latest row of each run id kept."""
        import pyarrow.parquet as pq

        parts = [p for p in self.parts() if p not in {b for b, _ in self.bad_parts()}]
        if len(parts) <= 1:
            return
        table = latest_per_run(self.tables())
        out = self.dir / f"part-{time.time_ns():020d}-{os.getpid()}-all.parquet"
        tmp = self.dir / ("." + out.name + ".tmp")
        pq.write_table(table.cast(self.schema) if table.schema.names == self.schema.names else table, tmp)
        os.replace(tmp, out)
        for p in parts:
            p.unlink()


TRACES_DIR = "traces.parquet"


class TraceStore:
    """DIR/traces.parquet/: one row per run (run_id, then each series as a list<float32> column), written with
    each flush of the results (a kill loses the traces of the runs since the last flush: fly them again with
    --ids). Read one run with `read_trace`."""

    def __init__(self, out: Path):
        self.dir = Path(out) / TRACES_DIR
        self.pending: list[dict] = []
        self._seq = 0

    def add(self, run_id: int, trace: dict) -> None:
        self.pending.append(dict(trace, run_id=int(run_id)))

    def flush(self) -> None:
        import pyarrow as pa
        import pyarrow.parquet as pq

        if not self.pending:
            return
        self.dir.mkdir(parents=True, exist_ok=True)
        names = [k for k in self.pending[0] if k != "run_id"]
        cols = {"run_id": pa.array([r["run_id"] for r in self.pending], pa.int64())}
        for k in names:
            cols[k] = pa.array([r[k] for r in self.pending], pa.list_(pa.float32()))
        path = self.dir / f"part-{time.time_ns():020d}-{os.getpid()}-{self._seq:05d}.parquet"
        self._seq += 1
        tmp = self.dir / ("." + path.name + ".tmp")
        pq.write_table(pa.table(cols), tmp, compression="zstd")
        os.replace(tmp, path)
        self.pending = []


def read_trace(out, run_id: int) -> dict:
    """The saved time series of one run (name -> float32 array); CampaignError when none was saved."""
    import numpy as np
    import pyarrow.compute as pc
    import pyarrow.parquet as pq

    d = Path(out) / TRACES_DIR
    found = None
    for p in sorted(d.glob("part-*.parquet")) if d.is_dir() else []:
        t = pq.read_table(p)
        hit = t.filter(pc.equal(t.column("run_id"), run_id))
        if hit.num_rows:
            found = hit.slice(hit.num_rows - 1)  # the latest trace of the run
    if found is None:
        raise CampaignError(f"{out}: no saved trace of run {run_id} (fly it with --ids {run_id} --save-traces)")
    return {k: np.asarray(found.column(k)[0].as_py(), dtype=np.float32) for k in found.column_names if k != "run_id"}


def latest_per_run(tables):
    """One table sorted by run id, the last row (in write order) of each run id."""
    import pyarrow as pa
    import pyarrow.compute as pc

    table = pa.concat_tables(tables, promote_options="default")
    table = table.replace_schema_metadata(tables[-1].schema.metadata)
    order = pc.sort_indices(table, sort_keys=[("run_id", "ascending")])  # stable: write order within a run id
    table = table.take(order)
    ids = table.column("run_id").to_pylist()
    keep = [i for i in range(len(ids)) if i == len(ids) - 1 or ids[i + 1] != ids[i]]
    return table.take(pa.array(keep, type=pa.int64())) if len(keep) != len(ids) else table


def read_results(path, problems: list | None = None, runs: int | None = None):
    """All rows of a results directory (or one Parquet file), sorted by run id, the latest row per run id.
    Parts that are not results are skipped and named in `problems` (when given)."""
    path = Path(path)
    if path.is_dir():
        store = ResultStore(path.parent, None, runs)
        store.dir = path
        if not store.parts():
            raise CampaignError(f"{path}: no results (no part-*.parquet files)")
        tables = store.tables()
        if problems is not None:
            problems.extend(store.problems)
        if not tables:
            raise CampaignError(f"{path}: no readable results part ({'; '.join(store.problems)[:200]})")
    elif path.is_file():
        table, why = _read_part(path)
        if table is None:
            raise CampaignError(f"{path}: not a campaign results file ({why})")
        tables = [table]
    else:
        raise CampaignError(f"{path}: no such results file or directory")
    return latest_per_run(tables)
