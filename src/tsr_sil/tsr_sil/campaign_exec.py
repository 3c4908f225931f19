"""Executing a campaign: the runs on Dask (an embedded LocalCluster or an external scheduler) or in this
process, rows recorded as they finish, live progress on stderr.

A run's row is a result of the run only: when the infrastructure fails (scheduler or worker lost, a cancelled
future, a lost connection, a worker running other code) the runs it held are *outstanding*, never rows; the
command says how many and `--resume` flies them.
"""
from __future__ import annotations

import contextlib
import json
import shutil
import logging
import signal
import sys
import time
from pathlib import Path

from .campaign_dispersions import CampaignError
from .campaign_file import Campaign
from .campaign_progress import Progress, Tally
from .campaign_runs import campaign_plan, code_version, plan_file_name, plan_hash, run_chunk, run_one
from .campaign_store import OutLock, ResultStore, StoreLocked, TraceStore, arrow_schema

CONNECT_TIMEOUT_S = 10.0  # bound of reaching a scheduler and hearing it answer as one (not a simulated quantity)
_DASK_LOGGERS = ("distributed", "distributed.scheduler", "distributed.core", "distributed.batched",
                 "distributed.client", "distributed.worker", "distributed.nanny", "distributed.comm",
                 "distributed.utils", "tornado", "tornado.application", "asyncio")


class Infrastructure(Exception):
    """The runs of a task could not be flown (not a result of the runs)."""


def probe_scheduler(address: str, timeout: float = CONNECT_TIMEOUT_S) -> dict:
    """The scheduler's identity, asked with a bounded wait; CampaignError (one line) when nothing answers or
    what answers is not a Dask scheduler."""
    import asyncio

    if not address.startswith(("tcp://", "tls://", "ws://", "wss://")):
        raise CampaignError(f"--scheduler {address!r}: expected an address like tcp://HOST:PORT")

    async def identity():
        from distributed.comm import connect

        comm = await connect(address, timeout=timeout)
        try:
            await comm.write({"op": "identity", "reply": True})
            return await comm.read()
        finally:
            comm.abort()

    try:
        reply = asyncio.run(asyncio.wait_for(identity(), timeout))
    except (TimeoutError, asyncio.TimeoutError, OSError) as exc:
        raise CampaignError(f"cannot reach the Dask scheduler at {address}: no answer within {timeout:g} s "
                            f"({type(exc).__name__})") from None
    except Exception as exc:  # noqa: BLE001  (a service that speaks another protocol: any error, e.g. MemoryError)
        raise CampaignError(f"{address} is not a Dask scheduler ({type(exc).__name__}: "
                            f"{' '.join(str(exc).split())[:80]})") from None
    except MemoryError as exc:
        raise CampaignError(f"{address} is not a Dask scheduler (MemoryError: {str(exc)[:60]})") from None
    if not isinstance(reply, dict) or reply.get("type") != "Scheduler":
        raise CampaignError(f"{address} is not a Dask scheduler (it answered {str(reply)[:60]!r})")
    return reply


def _quiet_dask() -> None:
    """Closing with tasks in flight (Ctrl-C, a lost scheduler) makes Dask log closed-comm errors: not ours."""
    for name in _DASK_LOGGERS:
        logging.getLogger(name).setLevel(logging.CRITICAL + 1)


@contextlib.contextmanager
def dask_session(scheduler: str | None, workers: int, dashboard: bool = True):
    """A Dask client for the campaign (None for workers == 0 without a scheduler), closed on exit with bounded
    waits; an embedded LocalCluster of `workers` processes when no scheduler is given."""
    if scheduler is None and workers == 0:
        yield None
        return
    from dask.distributed import Client, LocalCluster

    for name in _DASK_LOGGERS:  # what matters (runs outstanding, a lost scheduler) the campaign says in one line
        logging.getLogger(name).setLevel(logging.CRITICAL + 1)
    cluster = None
    if scheduler:
        probe_scheduler(scheduler)
        try:
            client = Client(scheduler, timeout=f"{CONNECT_TIMEOUT_S}s", set_as_default=False)
        except Exception as exc:  # noqa: BLE001
            raise CampaignError(f"cannot connect to the Dask scheduler at {scheduler}: {type(exc).__name__}: "
                                f"{' '.join(str(exc).split())[:80]}") from None
    else:
        on = dashboard and _has_bokeh()  # without bokeh the dashboard serves 404s: then none at all
        # a free port either way (the scheduler's HTTP server runs without the dashboard too; 8787 may be taken)
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                               dashboard_address="127.0.0.1:0", scheduler_kwargs={"dashboard": on},
                               silence_logs=logging.ERROR)
        client = Client(cluster, set_as_default=False)
        try:
            from distributed.diagnostics.plugin import WorkerPlugin

            class QuietWorkers(_QuietWorkers, WorkerPlugin):
                pass

            client.register_plugin(QuietWorkers())
        except Exception:  # noqa: BLE001  (cosmetic: tracebacks of the workers on Ctrl-C)
            pass
    try:
        yield client
    finally:
        _quiet_dask()
        for thing in (client, cluster):
            if thing is not None:
                with contextlib.suppress(Exception):
                    thing.close(timeout=10)


def _dashboard_link(client) -> str | None:
    """The dashboard's address when it answers (HTTP 200 within 3 s), else None."""
    import urllib.request

    if client is None:
        return None
    try:
        link = client.dashboard_link
        with urllib.request.urlopen(link, timeout=3) as reply:
            return link if reply.status == 200 else None
    except Exception:  # noqa: BLE001  (no dashboard, or not reachable from here)
        return None


def _has_bokeh() -> bool:
    try:
        import bokeh  # noqa: F401  (the dashboard needs it)
        return True
    except ImportError:
        return False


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


def check_workers(client, expected: str) -> int:
    """Number of workers; CampaignError naming the workers whose code version differs from this client's."""
    try:
        versions = client.run(code_version)
    except Exception as exc:  # noqa: BLE001  (a worker without tsr_sil cannot even say)
        raise CampaignError(f"the Dask workers cannot run tsr_sil ({type(exc).__name__}: "
                            f"{' '.join(str(exc).split())[:80]}): install the same tsr-sil on them") from None
    other = {w: v for w, v in versions.items() if v != expected}
    if other:
        w, v = next(iter(other.items()))
        raise CampaignError(f"{len(other)} of {len(versions)} Dask worker(s) run other code (e.g. {w}: {v}, here "
                            f"{expected}): install the same tsr-sil on them")
    return len(versions)


def prepare_out(c: Campaign, store: ResultStore, meta_path: Path, resume: bool) -> None:
    out = meta_path.parent
    if store.parts() or meta_path.exists():
        if not resume:
            raise CampaignError(f"{out} already holds a campaign: use --resume to continue it or another --out")
        try:
            previous = json.loads(meta_path.read_text())
        except (OSError, ValueError):
            raise CampaignError(f"{out}: campaign.json missing or unreadable; cannot resume safely") from None
        if not isinstance(previous, dict) or previous.get("identity") != c.identity():
            raise CampaignError(f"{out} holds a different campaign (file, seed or dispersions changed): "
                                "use another --out")


def _check_out_dir(out: Path) -> None:
    from tsr_msgs_py.cli_checks import UsageError, check_out_dir
    try:
        check_out_dir(out)
    except UsageError as exc:
        raise CampaignError(str(exc)) from None


@contextlib.contextmanager
def _locked_out(out: Path):
    """Create --out (and its missing parents), hold its lock; on a refusal inside, remove what was created."""
    top = out
    while not top.parent.exists() and top.parent != top:
        top = top.parent
    created = not top.exists()
    lock_existed = (out / ".lock").exists()
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise CampaignError(f"--out {out}: cannot create it ({exc.strerror or exc})") from None
    try:
        with OutLock(out):
            yield
    except CampaignError as exc:
        if not lock_existed and not isinstance(exc, StoreLocked):
            with contextlib.suppress(OSError):
                (out / ".lock").unlink()
        if created:
            with contextlib.suppress(OSError):
                d = out
                while True:
                    d.rmdir()
                    if d == top:
                        break
                    d = d.parent
        raise


def execute(c: Campaign, out: Path, *, workers: int, scheduler: str | None, resume: bool, quiet: bool,
            retry_failed: bool = False, ids=None, stop_when_ci: float | None = None, dashboard: bool = True,
            trace_every: int = 0,
            flush_every_s: float = 10.0, chunk: int = 1, trajectory=None) -> dict:
    """Run the campaign; returns a summary dict. Raises CampaignError for bad input before writing anything."""
    from .approaches import uses_plan
    if not uses_plan(getattr(c, "approach", "chapter")):  # its own guidance: the store and report need the plan
        raise CampaignError(f"approach {c.approach}: tsr-campaign flies only approaches that track the chapter "
                            "plan in this build; fly this file with bench/approach_campaign.py FILE --out RESULTS")
    t_start = time.monotonic()
    out = Path(out)
    _check_out_dir(out)
    with dask_session(scheduler, workers, dashboard) as client, _locked_out(out):
        store = ResultStore(out, arrow_schema(c), c.runs)
        meta_path = out / "campaign.json"
        prepare_out(c, store, meta_path, resume or retry_failed)
        version = code_version()
        n_workers = check_workers(client, version) if client is not None else 0
        link = _dashboard_link(client)
        if link and not quiet:
            print(f"[tsr-campaign] Dask dashboard: {link}", file=sys.stderr, flush=True)
        return _fly(c, out, store, meta_path, client, n_workers, version, quiet=quiet, retry_failed=retry_failed,
                    ids=ids, stop_when_ci=stop_when_ci, flush_every_s=flush_every_s, chunk=chunk, t_start=t_start,
                    trace_every=trace_every,
                    label="in-process" if client is None else (scheduler or f"LocalCluster({workers})"),
                    trajectory=trajectory)


def _fly(c, out, store, meta_path, client, n_workers, version, *, quiet, retry_failed, ids, stop_when_ci,
         flush_every_s, chunk, t_start, label, trajectory, trace_every) -> dict:
    moved = store.quarantine()
    if moved:
        print(f"tsr-campaign: {len(moved)} result part(s) are not results of this campaign, moved to "
              f"{out / 'quarantine'} (their runs fly again): {'; '.join(moved)[:400]}", file=sys.stderr)
    store.flush()  # rows a killed run left in the journal become a part first (bad lines named below)
    finished = store.finished()
    if store.problems:
        print(f"tsr-campaign: ignored (those runs fly again): {'; '.join(store.problems)[:400]}", file=sys.stderr)
    done_ids = {i for i, st in finished.items() if not (retry_failed and st == "failed")}
    wanted = range(c.runs) if ids is None else ids
    todo = (i for i in wanted if i not in done_ids)  # lazy: a campaign of 10^7 runs is not a list
    traj = trajectory if trajectory is not None else campaign_plan(c)
    (out / "plans").mkdir(exist_ok=True)
    plan_path = out / "plans" / plan_file_name(c)
    if not plan_path.exists() and c.plan_file:
        shutil.copyfile(c.plan_file, plan_path)  # the pinned file, byte for byte (its hash), for replay
    elif not plan_path.exists():
        traj.save(plan_path)  # the plan the runs flew, for replay
    meta = {"identity": c.identity(), "runs": c.runs, "runs_given": c.runs_per_point or c.runs, "plan": plan_path.name, "name": c.name,
            "code_version": version, "plan_hash": plan_hash(traj), "pinned_plan": c.plan_file}
    meta_path.write_text(json.dumps(meta, indent=1))
    nominal_path = out / "nominal.json"
    if not nominal_path.exists():  # the report's reference: the configuration without dispersions
        nominal = run_one(dict(c.to_payload(), plan_hash=meta["plan_hash"], code_version=version), -1, traj,
                          nominal=True)
        nominal_path.write_text(json.dumps(nominal, default=float))
    (out / "campaign.yaml").write_text(c.source)

    tally = Tally(c.capture_tolerance_m, truncated=c.end_time_s is not None, runs=c.runs)
    tally.add_table_rows(store.tables())
    progress = Progress(c.runs if ids is None else len(ids), tally, quiet, n_before=len(done_ids))
    state = {"interrupted": False, "outstanding_reason": "", "stopped_by_ci": False, "ran": 0, "new_ids": set()}
    counts = {"ok": 0, "failed": 0, "diverged": 0}
    flushed = [time.monotonic()]

    traces = TraceStore(out)

    def flush() -> None:
        store.flush()
        traces.flush()

    def take(rows) -> None:
        """Record finished rows at once (journal), count them, show progress, write Parquet every so often."""
        for row in rows:
            trace = row.pop("_trace", None)
            if trace is not None:
                traces.add(row["run_id"], trace)
            store.record(row)
            counts[row["status"]] = counts.get(row["status"], 0) + 1
            state["ran"] += 1
            state["new_ids"].add(int(row["run_id"]))
            tally.add(row)
            progress.update()
        if time.monotonic() - flushed[0] > flush_every_s:
            flush()
            flushed[0] = time.monotonic()

    def stop_now() -> bool:
        if stop_when_ci is not None and tally.prefix_ci_width() < stop_when_ci:
            state["stopped_by_ci"] = True
        return state["stopped_by_ci"]

    def on_term(signum, frame):
        raise KeyboardInterrupt

    prev_handler = signal.signal(signal.SIGTERM, on_term)
    t_loop = time.monotonic()
    payload = c.to_payload()
    payload["code_version"] = version
    payload["plan_hash"] = plan_hash(traj)
    payload["trace_every"] = int(trace_every)
    try:
        if client is None:
            for i in todo:
                if stop_now():
                    break
                take([run_one(payload, i, traj)])
        else:
            _fly_on_dask(client, payload, traj, todo, chunk, max(8, 4 * max(1, n_workers)), take, stop_now, state)
    except KeyboardInterrupt:
        state["interrupted"] = True
    finally:
        signal.signal(signal.SIGTERM, prev_handler)
        flush()
        progress.close()
    loop_wall = time.monotonic() - t_loop
    finished_now = store.finished()
    target = range(c.runs) if ids is None else ids
    new_ids = state["new_ids"]
    outstanding = sum(1 for i in target if i not in finished_now or (retry_failed and finished_now[i] == "failed"
                                                                    and i not in new_ids))
    if not state["interrupted"] and not outstanding:
        store.compact()
    n_new = state["ran"]
    return {"campaign": c.name, "out": str(out), "results": str(store.dir), "runs": c.runs,
            "skipped_finished": len(done_ids), "ran": n_new, "status_counts": counts,
            "interrupted": state["interrupted"], "outstanding": outstanding,
            "outstanding_reason": state["outstanding_reason"], "stopped_by_ci": state["stopped_by_ci"],
            "estimate": tally.summary(), "wall_s": time.monotonic() - t_start, "runs_wall_s": loop_wall,
            "setup_wall_s": t_loop - t_start, "runs_per_s": n_new / loop_wall if loop_wall > 0 else None,
            "workers": label, "code_version": version, "plan": str(plan_path), "plan_hash": payload["plan_hash"]}


def _fly_on_dask(client, payload, traj, todo, chunk, window, take, stop_now, state) -> None:
    """Submit chunks of run ids, at most `window` in flight; a task that does not come back with rows is an
    infrastructure failure: its runs stay outstanding (never rows) and, once the client is no longer connected,
    nothing more is submitted."""
    from dask.distributed import as_completed

    try:
        traj_f = client.scatter(traj, broadcast=True, hash=False)
        payload_f = client.scatter(payload, broadcast=True, hash=False)
    except Exception as exc:  # noqa: BLE001
        state["outstanding_reason"] = f"{type(exc).__name__}: {' '.join(str(exc).split())[:120]}"
        return
    in_flight: dict = {}
    ac = as_completed(loop=client.loop)

    def submit_more() -> None:
        while len(in_flight) < window and not stop_now() and client.status == "running":
            ids = [i for _, i in zip(range(chunk), todo)]
            if not ids:
                return
            fut = client.submit(run_chunk, payload_f, ids, traj_f, pure=False, retries=0)
            in_flight[fut] = ids
            ac.add(fut)

    try:
        submit_more()
        for fut in ac:
            in_flight.pop(fut, None)
            try:
                rows = fut.result(timeout=None)
            except Exception as exc:  # noqa: BLE001  (a lost worker or scheduler, a cancelled future)
                if not state["outstanding_reason"]:
                    state["outstanding_reason"] = f"{type(exc).__name__}: {' '.join(str(exc).split())[:120]}"
                rows = []
            take(rows)
            if stop_now():
                break
            submit_more()
    except Exception as exc:  # noqa: BLE001  (the connection itself failed)
        if not state["outstanding_reason"]:
            state["outstanding_reason"] = f"{type(exc).__name__}: {' '.join(str(exc).split())[:120]}"
    finally:
        if in_flight:
            with contextlib.suppress(Exception):
                client.cancel(list(in_flight))  # one call (a cancel per future is a round trip each)
