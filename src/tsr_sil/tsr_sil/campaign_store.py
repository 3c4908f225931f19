"""The results store of a campaign: DIR/results.parquet/ (Parquet parts) and DIR/journal.jsonl (rows not yet in
a part), the Arrow schema of a row, and reading the results back.
"""
from __future__ import annotations

import json
import os
import time
from pathlib import Path

from .campaign_dispersions import QUANTITIES, CampaignError

SCHEMA_VERSION = 1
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
    for d in c.dispersions:
        q = QUANTITIES[d.name]
        typ = pa.string() if q.choices is not None else (pa.int64() if q.integer else pa.float64())
        fields.append(pa.field(f"d_{d.name}", typ))
    fields += [pa.field(k, pa.float64()) for k in METRIC_COLUMNS]
    fields += [pa.field("steps", pa.int64()), pa.field("dropped_commands", pa.int64()),
               pa.field("wall_s", pa.float64()), pa.field("cpu_s", pa.float64()), pa.field("worker", pa.string())]
    meta = {"tsr_campaign": json.dumps({"schema": SCHEMA_VERSION, "name": c.name, "seed": c.seed,
                                        "capture_tolerance_m": c.capture_tolerance_m, "end_time_s": c.end_time_s,
                                        "dispersions": {d.name: d.describe() for d in c.dispersions},
                                        "plant_model": c.plant_model, "controller": c.controller})}
    return pa.schema(fields, metadata=meta)


class ResultStore:
    """DIR/results.parquet/: one Parquet part per flush, each written to a temporary name and renamed, so a
    killed campaign leaves only complete parts."""

    def __init__(self, out: Path, schema):
        self.dir = Path(out) / RESULTS_DIR
        self.schema = schema
        self._seq = 0
        self._journal_fh = None

    @property
    def journal(self) -> Path:
        """Rows finished since the last part, one JSON line each (a line cut by a kill is ignored)."""
        return self.dir.parent / "journal.jsonl"

    def parts(self) -> list[Path]:
        return sorted(self.dir.glob("part-*.parquet")) if self.dir.is_dir() else []

    def journal_rows(self) -> list[dict]:
        rows = []
        try:
            text = self.journal.read_text()
        except OSError:
            return rows
        for line in text.splitlines():
            try:
                rows.append(json.loads(line))
            except ValueError:
                pass  # the last line of a killed writer
        return rows

    def finished_ids(self) -> set[int]:
        import pyarrow.parquet as pq
        ids: set[int] = {int(r["run_id"]) for r in self.journal_rows() if "run_id" in r}
        for p in self.parts():
            ids.update(pq.read_table(p, columns=["run_id"]).column("run_id").to_pylist())
        return ids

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
        """Merge the parts into one, sorted by run id (duplicates from a kill during a previous compaction dropped)."""
        import pyarrow.parquet as pq

        parts = self.parts()
        if len(parts) <= 1:
            return
        table = read_results(self.dir)
        out = self.dir / f"part-{time.time_ns():020d}-{os.getpid()}-all.parquet"
        tmp = self.dir / ("." + out.name + ".tmp")
        pq.write_table(table.cast(self.schema) if table.schema.names == self.schema.names else table, tmp)
        os.replace(tmp, out)
        for p in parts:
            p.unlink()


def read_results(path):
    """All rows of a results directory (or one Parquet file), sorted by run id, first row per run id kept."""
    import pyarrow as pa
    import pyarrow.compute as pc
    import pyarrow.parquet as pq

    path = Path(path)
    if path.is_dir():
        parts = sorted(path.glob("part-*.parquet"))
        if not parts:
            raise CampaignError(f"{path}: no results (no part-*.parquet files)")
        tables = [pq.read_table(p) for p in parts]
        table = pa.concat_tables(tables, promote_options="default")
        table = table.replace_schema_metadata(tables[0].schema.metadata)
    elif path.is_file():
        try:
            table = pq.read_table(path)
        except (OSError, pa.ArrowInvalid) as exc:
            raise CampaignError(f"{path}: not a readable Parquet file ({exc})") from None
    else:
        raise CampaignError(f"{path}: no such results file or directory")
    order = pc.sort_indices(table, sort_keys=[("run_id", "ascending")])
    table = table.take(order)
    ids = table.column("run_id").to_pylist()
    keep = [i for i, r in enumerate(ids) if i == 0 or ids[i - 1] != r]
    return table.take(pa.array(keep, type=pa.int64())) if len(keep) != len(ids) else table

