"""The chain planning model (tsr_planner.chain_ocp): its kinematics, a coarse solve that satisfies its own
dynamics and constraints, and tsr-plan --model chain's bad-input line."""
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from tsr_planner import chain_ocp as co


def test_a_straight_line_paying_out_freely_keeps_its_strain_and_its_beads_slide():
    """No drift, no thrust, constant pay-out, every material point at the exit velocity: the line stays straight
    and unstrained, the beads (fixed fractions of the line) move at s_j l0', the material does not accelerate."""
    cfg = co.ChainConfig(beads=3, omega=0.0)
    f = co.dynamics_function(cfg)
    l0, ld = 100.0, 7.0
    e = np.array([0.6, -0.8])
    x = co.initial_state(cfg, l0 * e, ld * e, l0, ld)
    xd, tens = (np.array(v).ravel() for v in f(x, np.zeros(3)))
    assert np.allclose(tens, 0.0, atol=1e-9)
    for j in range(1, 4):
        assert np.allclose(xd[2 * (j - 1):2 * j], j / 4 * ld * e, atol=1e-12)
    assert np.allclose(xd[6:12], 0.0, atol=1e-12)  # material accelerations of the beads
    assert np.allclose(xd[12:14], ld * e) and np.allclose(xd[14:16], 0.0, atol=1e-12)
    # stretch the line by 1e-3: every segment at EA 1e-3 (the rate term vanishes: the stretch is steady)
    x2 = co.initial_state(cfg, 1.001 * l0 * e, ld * 1.001 * e, l0, ld)
    x2[6:12] = np.ravel([ld * 1.001 * e] * 3)
    _, tens2 = (np.array(v).ravel() for v in f(x2, np.zeros(3)))
    assert np.allclose(tens2, cfg.EA_N * 1e-3, rtol=1e-6)


@pytest.fixture(scope="module")
def coarse_plan():
    cfg = co.from_scenario(beads=1, intervals=40)  # coarse: a fast test (~4 s solve)
    return cfg, co.plan_from_scenario(cfg)


def test_coarse_chain_plan_meets_its_constraints(coarse_plan):
    cfg, sol = coarse_plan
    assert sol["ok"], sol["status"]
    o = 4 * cfg.beads
    x, u, t = sol["x"], sol["u"], sol["t"]
    assert np.min(sol["tension"][:, 1:]) >= cfg.tension_floor_N - 1e-6  # a string cannot push
    assert np.min(x[o + 5]) >= -1e-7  # passive reel: l0' >= 0
    assert np.all(u[2] >= cfg.deploy_accel_min - 1e-7) and np.all(u[2] <= cfg.deploy_accel_max + 1e-7)
    assert np.max(np.hypot(u[0], u[1])) <= cfg.thrust_max_N + 1e-7
    assert np.allclose(x[o:o + 2, -1], (1000.0, -1000.0), atol=1e-6) and np.allclose(x[o + 2:o + 4, -1], 0, atol=1e-6)
    assert x[o + 4, -1] > math.hypot(1000.0, 1000.0)  # paid out at least the range
    assert t[0] == 0.0 and t[-1] == pytest.approx(cfg.t_f)


def test_coarse_chain_plan_satisfies_its_dynamics(coarse_plan):
    """The plan's controls re-integrated on the chain model (scipy Radau, rtol 1e-9) end near the plan.
    Tolerances (measured: 0.22 m, 1.0 m, 0.26 m/s on this 40-interval grid): C's end within 1 m of the capture
    point, its path within 2 m of the plan (0.14 % of the range), its end speed below 0.5 m/s."""
    cfg, sol = coarse_plan
    r = co.reintegrate(sol)
    assert r["success"], r["message"]
    o = 4 * cfg.beads
    dev = np.hypot(*(r["x"][o:o + 2] - sol["x"][o:o + 2]))
    assert dev[-1] < 1.0
    assert np.max(dev) < 2.0
    assert np.hypot(*r["x"][o + 2:o + 4, -1]) < 0.5
    assert np.min(r["x"][o + 5]) >= -1e-6  # the reel did not run backwards


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "tsr_planner.cli", *args], capture_output=True, text=True,
                          timeout=60, env=dict(os.environ, PYTHONWARNINGS="ignore"))


@pytest.mark.parametrize("args, words", [
    (["--model", "chain", "--chain-beads", "0"], ["beads=0", "[1, 10]"]),
    (["--model", "chain", "--chain-ea", "nan"], ["EA_N"]),
    (["--model", "chain", "--chain-intervals", "3"], ["intervals=3"]),
    (["--model", "chain", "--cost", "fuel"], ["--cost fuel", "--model chain"]),
    (["--model", "chain", "--free-tf"], ["--free-tf"]),
    (["--chain-beads", "2"], ["--chain-beads", "needs --model chain"]),
])
def test_chain_cli_bad_input_is_one_line_exit_2(args, words):
    proc = _cli(*args)
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("tsr-plan: error: "), proc.stderr
    assert proc.stdout == ""
    for w in words:
        assert w in lines[0], (w, lines[0])


def test_chain_cli_solves_and_writes_the_documented_npz(tmp_path):
    import json
    out = tmp_path / "chain_plan"  # written at exactly this path (no .npz appended)
    proc = _cli("--model", "chain", "--chain-beads", "1", "--chain-intervals", "20", "--out", str(out), "--json",
                "--quiet")
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    assert summary["ok"] and summary["beads"] == 1 and summary["tension_min_N"] >= 0.05 - 1e-6
    z = np.load(out)
    assert z["x"].shape == (co.state_size(1), z["t"].size) and z["tension"].shape == (2, z["t"].size)
    assert json.loads(str(z["info_json"]))["config"]["beads"] == 1
