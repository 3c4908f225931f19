"""Shared by the campaign tests: a small campaign, row comparison, and a real external Dask cluster."""
import math
import os
import subprocess
import sys
import socket
import tempfile
import time
from pathlib import Path

import yaml

# one plan cache per test session (subprocesses inherit it), not the user's ~/.cache
os.environ.setdefault("TSR_PLAN_CACHE", tempfile.mkdtemp(prefix="tsr_plan_cache_"))

from tsr_sil import campaign  # noqa: E402

VENV_BIN = Path(sys.executable).parent


# a short, fast campaign (the first 10 s of the chapter scenario) with every kind of dispersion
SMALL = {
    "name": "small", "deviation": True, "runs": 6, "seed": 7, "end_time_s": 10.0,
    "dispersions": {
        "l0": {"dist": "normal", "mean": 1.0, "std": 0.02},
        "theta_dot0": {"dist": "uniform", "low": -0.001, "high": 0.001},
        "m_B": {"dist": "normal", "mean": 2.0, "std": 0.04},
        "thrust_scale_F_Bz": {"dist": "normal", "mean": 1.0, "std": 0.03},
        "misalignment_F_Bx": {"dist": "normal", "mean": 0.0, "std": 0.01},
        "deploy_accel_bias": {"dist": "normal", "mean": 0.0, "std": 0.001},
        "sensor_noise_phi": {"dist": "uniform", "low": 0.0, "high": 5e-4},
        "sensor_latency": {"dist": "choice", "values": [0, 1, 2]},
        "fault_thruster": {"dist": "choice", "values": ["none", "F_M"]},
        "fault_mode": "scale",
        "fault_value": {"dist": "uniform", "low": 0.0, "high": 0.5},
        "fault_start_s": {"dist": "uniform", "low": 0.0, "high": 5.0},
        "fault_duration_s": 2.0,
        "command_drop": {"dist": "uniform", "low": 0.0, "high": 0.1},
        "mu": 0.0045,
    },
}


def write(tmp_path, data, name="c.yaml"):
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data))
    return path


def rows(out):
    return [{k: v for k, v in r.items() if k not in campaign.NONIDENTITY_COLUMNS}
            for r in campaign.read_results(Path(out) / campaign.RESULTS_DIR).to_pylist()]


def same(a, b):
    def eq(x, y):
        return x == y or (isinstance(x, float) and isinstance(y, float) and math.isnan(x) and math.isnan(y))
    return len(a) == len(b) and all(r.keys() == s.keys() and all(eq(r[k], s[k]) for k in r) for r, s in zip(a, b))


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_cluster(tmp_path, workers=2, worker_env=None):
    """Generator: a real `dask scheduler` and `workers` `dask worker`s on localhost (separate processes), as
    (address, {"scheduler": Popen, "workers": [Popen]}); stopped by PID when closed."""
    port = free_port()
    addr = f"tcp://127.0.0.1:{port}"
    procs = []
    log = open(tmp_path / "dask.log", "w")
    try:
        procs.append(subprocess.Popen([str(VENV_BIN / "dask"), "scheduler", "--host", "127.0.0.1", "--port", str(port),
                                       "--no-dashboard"], stdout=log, stderr=subprocess.STDOUT))
        env = dict(os.environ, **(worker_env or {}))
        for _ in range(workers):
            procs.append(subprocess.Popen([str(VENV_BIN / "dask"), "worker", addr, "--nthreads", "1", "--no-nanny",
                                           "--host", "127.0.0.1", "--no-dashboard"], stdout=log,
                                          stderr=subprocess.STDOUT, cwd=tmp_path, env=env))
        from dask.distributed import Client
        deadline = time.monotonic() + 90
        while True:
            try:
                with Client(addr, timeout="2s", set_as_default=False) as client:
                    client.wait_for_workers(workers, timeout=60)
                break
            except (OSError, TimeoutError):
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.2)
        yield addr, {"scheduler": procs[0], "workers": procs[1:]}
    finally:
        for p in procs[::-1]:
            if p.poll() is None:
                p.terminate()
        for p in procs:
            try:
                p.wait(timeout=15)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        log.close()
