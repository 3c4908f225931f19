"""Executing a campaign: the runs on Dask (an embedded LocalCluster or an external scheduler) or in this
process, rows recorded as they finish, progress on stderr.
"""
from __future__ import annotations

import json
import math
import signal
import sys
import time
from pathlib import Path

from .campaign_dispersions import CampaignError
from .campaign_file import Campaign
from .campaign_runs import plan_spec, run_chunk, run_one, run_seed
from .campaign_store import METRIC_COLUMNS, ResultStore, arrow_schema


class Progress:
    def __init__(self, total: int, done0: int, quiet: bool):
        self.total, self.done0, self.quiet = total, done0, quiet
        self.done, self.failed = done0, 0
        self.t0 = time.monotonic()
        self._last = 0.0
        self._tty = sys.stderr.isatty()

    def update(self, row: dict, force: bool = False) -> None:
        if row is not None:
            self.done += 1
            self.failed += row["status"] != "ok"
        now = time.monotonic()
        if self.quiet or (not force and now - self._last < (0.25 if self._tty else 2.0)):
            return
        self._last = now
        el = now - self.t0
        rate = (self.done - self.done0) / el if el > 0 else 0.0
        eta = (self.total - self.done) / rate if rate > 0 else math.inf
        width = 30
        filled = int(width * self.done / max(1, self.total))
        bar = "#" * filled + "." * (width - filled)
        eta_s = f"{eta:5.0f} s" if math.isfinite(eta) else "    ? s"
        line = (f"[tsr-campaign] [{bar}] {self.done}/{self.total} runs ({self.failed} not ok), {rate:5.1f} runs/s, "
                f"ETA {eta_s}")
        print(("\r" + line) if self._tty else line, end="" if self._tty else "\n", file=sys.stderr, flush=True)

    def close(self) -> None:
        self.update(None, force=True)
        if self._tty and not self.quiet:
            print(file=sys.stderr)


def connect(scheduler: str | None, workers: int):
    """(client, cluster or None). Raises CampaignError for an unreachable scheduler."""
    import logging

    from dask.distributed import Client, LocalCluster

    if scheduler:
        if not scheduler.startswith(("tcp://", "tls://", "inproc://", "ws://", "wss://")):
            raise CampaignError(f"--scheduler {scheduler!r}: expected an address like tcp://HOST:PORT")
        try:
            return Client(scheduler, timeout="5s", set_as_default=False), None
        except (OSError, TimeoutError, ValueError) as exc:
            raise CampaignError(f"cannot reach the Dask scheduler at {scheduler}: {exc}") from None
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                           dashboard_address=None, silence_logs=logging.ERROR)
    client = Client(cluster, set_as_default=False)
    try:
        from distributed.diagnostics.plugin import WorkerPlugin

        class QuietWorkers(_QuietWorkers, WorkerPlugin):
            pass

        client.register_plugin(QuietWorkers())
    except Exception:  # noqa: BLE001  (cosmetic: tracebacks of the workers on Ctrl-C)
        pass
    return client, cluster


class _QuietWorkers:
    """Worker plugin of the embedded cluster: a terminal Ctrl-C (SIGINT to the whole process group) is handled by
    the client, which keeps the finished runs and closes the cluster; the worker processes ignore it."""

    name = "tsr-campaign-ignore-sigint"

    def setup(self, worker):
        import threading
        if threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGINT, signal.SIG_IGN)

    def teardown(self, worker):
        pass


def _check_out(c, store, meta_path, resume: bool) -> None:
    out = meta_path.parent
    if store.parts() or meta_path.exists():
        if not resume:
            raise CampaignError(f"{out} already holds a campaign: use --resume to continue it or another --out")
        try:
            previous = json.loads(meta_path.read_text())
        except (OSError, ValueError):
            raise CampaignError(f"{out}: campaign.json missing or unreadable; cannot resume safely") from None
        if previous.get("identity") != c.identity():
            raise CampaignError(f"{out} holds a different campaign (file, seed or dispersions changed): "
                                "use another --out")


def execute(c: Campaign, out: Path, *, workers: int, scheduler: str | None, resume: bool, quiet: bool,
            flush_every_s: float = 10.0, chunk: int = 1) -> dict:
    """Run the campaign; returns a summary dict. Raises CampaignError for bad input before writing anything."""
    from . import core_loop

    t_start = time.monotonic()
    out = Path(out)
    schema = arrow_schema(c)
    store = ResultStore(out, schema)
    meta_path = out / "campaign.json"
    external = connect(scheduler, workers) if scheduler else None  # an unreachable scheduler: before anything
    try:
        _check_out(c, store, meta_path, resume)
    except CampaignError:
        if external is not None:
            external[0].close()
        raise
    done_ids = store.finished_ids() if resume else set()
    todo = [i for i in range(c.runs) if i not in done_ids]
    if external is not None:
        client, cluster = external
    else:
        client, cluster = (None, None) if workers == 0 else connect(None, workers)
    loop_wall = 0.0
    interrupted = False
    prev_handler = signal.getsignal(signal.SIGTERM)
    try:
        traj = core_loop.plan(plan_spec(c))
        out.mkdir(parents=True, exist_ok=True)
        (out / "plans").mkdir(exist_ok=True)
        plan_path = out / "plans" / f"plan-{plan_spec(c).key()}.npz"
        if not plan_path.exists():
            traj.save(plan_path)  # the plan the runs flew, for replay
        meta = {"identity": c.identity(), "runs": c.runs, "plan": plan_path.name, "name": c.name}
        meta_path.write_text(json.dumps(meta, indent=1))
        (out / "campaign.yaml").write_text(c.source)

        def on_term(signum, frame):
            raise KeyboardInterrupt

        signal.signal(signal.SIGTERM, on_term)
        progress = Progress(c.runs, len(done_ids), quiet)
        store.flush()  # rows a killed run left in the journal become a part first
        payload = c.to_payload()
        counts = {"ok": 0, "failed": 0, "diverged": 0}
        t_loop = time.monotonic()
        flushed = [time.monotonic()]  # when Parquet was last written

        def take(rows) -> None:
            """Record finished rows at once (journal), count them, show progress, write Parquet every so often."""
            for row in rows:
                store.record(row)
                counts[row["status"]] = counts.get(row["status"], 0) + 1
                progress.update(row)
            if time.monotonic() - flushed[0] > flush_every_s:
                store.flush()
                flushed[0] = time.monotonic()

        try:
            if client is None:
                for i in todo:
                    take([run_one(payload, i, traj)])
            else:
                from dask.distributed import as_completed

                traj_f = client.scatter(traj, broadcast=True, hash=False)
                payload_f = client.scatter(payload, broadcast=True, hash=False)
                chunks = [todo[k:k + chunk] for k in range(0, len(todo), chunk)]
                futures = [client.submit(run_chunk, payload_f, ids, traj_f, pure=False, retries=0) for ids in chunks]
                try:
                    for fut in as_completed(futures, loop=client.loop):
                        try:
                            rows = fut.result()
                        except Exception as exc:  # noqa: BLE001  (a lost worker: the chunk's runs become rows)
                            rows = [dict({k: math.nan for k in METRIC_COLUMNS}, run_id=i, seed=run_seed(c.seed, i),
                                         steps=0, dropped_commands=0, status="failed", wall_s=math.nan,
                                         reason=f"task error: {type(exc).__name__}: {exc}"[:500], worker="")
                                    for i in chunks[futures.index(fut)]]
                        take(rows)
                finally:
                    left = [f for f in futures if not f.done()]
                    if left:
                        try:
                            client.cancel(left)  # one call (a cancel per future is a round trip each)
                        except Exception:  # noqa: BLE001  (closing anyway)
                            pass
        except KeyboardInterrupt:
            interrupted = True
        finally:
            store.flush()
            progress.close()
        loop_wall = time.monotonic() - t_loop
        if not interrupted:
            store.compact()
    finally:
        signal.signal(signal.SIGTERM, prev_handler)
        if cluster is not None:
            import logging
            # closing with cancelled tasks in flight makes the scheduler log closed-comm errors: not ours to show
            for name in ("distributed", "distributed.scheduler", "distributed.core", "distributed.batched",
                         "distributed.client", "distributed.worker", "distributed.nanny"):
                logging.getLogger(name).setLevel(logging.CRITICAL + 1)  # the scheduler logs these at CRITICAL
        if client is not None:
            try:
                client.close(timeout=10)
            except Exception:  # noqa: BLE001
                pass
        if cluster is not None:
            try:
                cluster.close(timeout=10)
            except Exception:  # noqa: BLE001
                pass
    wall = time.monotonic() - t_start
    n_new = sum(counts.values())
    return {"campaign": c.name, "out": str(out), "results": str(store.dir), "runs": c.runs,
            "skipped_finished": len(done_ids), "ran": n_new, "status_counts": counts, "interrupted": interrupted,
            "wall_s": wall, "runs_wall_s": loop_wall, "setup_wall_s": t_loop - t_start,
            "runs_per_s": n_new / loop_wall if loop_wall > 0 else None,
            "workers": "in-process" if client is None else (scheduler or f"LocalCluster({workers})"),
            "plan": str(out / "plans")}

