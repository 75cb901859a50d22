"""Campaigns (issue 11): strict campaign.yaml, seeded draws, the store, local pool = Dask, kill and resume."""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from synth.campaign import load_config, run_campaign, wilson, write_report
from synth.campaign.config import parse_config
from synth.campaign.draws import design_points, draw_sample, sample_design
from synth.campaign.store import Store
from synth.cli import main
from synth.errors import OutputError, SpecError
from synth.spec.model import initial_z, load_spec, zbar_from_z
from synth.spec.yamlio import loads_yaml

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "specs" / "paper.yaml"

# Sampled mode (Ts = 2 ms) over 0.1 s with noise: a few tenths of a second per sample.
FAST = """\
samples: 3
seed: 11
horizon: 0.1
backend: c
draws:
  theta: {dist: uniform, spread: 0.3}
  g: {family: scale, low: 0.5, high: 1.5, both_signs: true}
  initial: {fraction: 0.5}
  noise: {sigma: 0.001}
  sample_period: 0.002
sweep:
  parameters:
    beta2.pinf: [0.03, 0.05]
"""

# Continuous mode (no sample period, no noise): Radau's Newton solves reach every bit of the
# trajectory, so the BLAS thread count of the process that ran a sample shows in its row.
CONTINUOUS = """\
samples: 3
seed: 11
horizon: 0.1
backend: c
draws:
  theta: {dist: uniform, spread: 0.3}
  g: {family: scale, low: 0.5, high: 1.5, both_signs: true}
  initial: {fraction: 0.5}
"""


def _cfg(tmp_path: Path, text: str, name: str = "c.yaml") -> Path:
    p = tmp_path / name
    p.write_text(textwrap.dedent(text))
    return p


def _outcomes(folder: Path) -> list[tuple]:
    s = Store(folder)
    try:
        return [r.outcome() for r in s.rows()]
    finally:
        s.close()


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> tuple[Path, list[tuple]]:
    """The fast campaign on one local worker, in this process."""
    tmp = tmp_path_factory.mktemp("ref")
    cfg = load_config(_cfg(tmp, FAST))
    run = run_campaign(PAPER, cfg, tmp / "out", workers=1, quiet=True)
    assert run.ran == run.total == 6
    return tmp / "out", _outcomes(tmp / "out")


# ----------------------------------------------------------------------------- config

BAD = [
    ("samples: 0\nseed: 1\nhorizon: 1\n", "samples", 1),
    ("samples: 3\nseed: 1\n", "horizon", None),
    ("samples: 3\nseed: 1.5\nhorizon: 1\n", "seed", 2),
    ("samples: 3\nseed: 1\nhorizon: 1\nbogus: 2\n", "bogus", 4),
    ("samples: 3\nseed: 1\nhorizon: 1\nbackend: fortran\n", "backend", 4),
    ("samples: 3\nseed: 1\nhorizon: 1\ndraws: {theta: {dist: cauchy, spread: 1}}\n", "draws.theta.dist", 4),
    ("samples: 3\nseed: 1\nhorizon: 1\ndraws: {g: {family: scale, low: 2, high: 1}}\n", "draws.g.high", 4),
    ("samples: 3\nseed: 1\nhorizon: 1\ndraws: {g: {family: scale, low: -1}}\n", "draws.g.low", 4),
    ("samples: 3\nseed: 1\nhorizon: 1\ndraws: {initial: {fraction: 1.5}}\n", "draws.initial.fraction", 4),
    ("samples: 3\nseed: 1\nhorizon: 1\ndraws: {noise: {sigma: 0.1}}\n", "draws.noise", 4),
    ("samples: 3\nseed: 1\nhorizon: 1\ndraws: {sample_period: -1}\n", "draws.sample_period", 4),
    ("samples: 3\nseed: 1\nhorizon: 1\nsweep: {parameters: {iota: [1, 2]}}\n", "sweep.parameters.iota", 4),
    ("samples: 3\nseed: 1\nhorizon: 1\nsweep:\n  parameters:\n    u_max: []\n", "sweep.parameters.u_max", 6),
    ("samples: 3\nseed: 1\nhorizon: 1\nsweep:\n  parameters:\n    u_max: {low: 1, high: 2}\n",
     "sweep.parameters.u_max", 6),
    ("samples: 3\nseed: 1\nhorizon: 1\nsweep:\n  parameters:\n    nussbaum: [1, 2]\n",
     "sweep.parameters.nussbaum", 6),
    ("samples: 3\nseed: 1\nhorizon: 1\nsweep:\n  mode: grid\n  points: 3\n  parameters: {u_max: [1]}\n",
     "sweep.points", 6),
    ("samples: 3\nseed: 1\nhorizon: 1\nsweep: {parameters: {lambda: [2, 2]}}\n", "sweep.parameters.lambda", 4),
    ("samples: 3\nseed: 1\nhorizon: 1\ncases: []\n", "cases", 4),
    ("samples: 3\nseed: 1\nhorizon: 1\ncases: [case1, case1]\n", "cases", 4),   # would weigh double
    ("samples: 3\nseed: 1\nhorizon: 1\nmax_steps: 0\n", "max_steps", 4),
    ("- 1\n- 2\n", "", None),
]


@pytest.mark.parametrize(("text", "field", "line"), BAD)
def test_bad_config_names_field_and_line(text, field, line):
    with pytest.raises(SpecError) as exc:
        parse_config(loads_yaml(text.encode(), "c.yaml"), "c.yaml")
    assert (exc.value.field or "") == field, str(exc.value)
    if line is not None:
        assert exc.value.line == line, str(exc.value)
    assert "\n" not in str(exc.value)


def test_invalid_sweep_point_is_refused_before_running(tmp_path):
    # beta2.pinf above beta2.p0 = 2.4 is no funnel: the spec's own validation refuses it.
    cfg = load_config(_cfg(tmp_path, "samples: 1\nseed: 1\nhorizon: 0.1\nsweep: {parameters: "
                                     "{beta2.pinf: [0.03, 5]}}\n"))
    with pytest.raises(SpecError, match="sweep point beta2.pinf = 5"):
        run_campaign(PAPER, cfg, tmp_path / "out", workers=1, quiet=True)
    assert not (tmp_path / "out").exists()


def test_cli_bad_config_exits_2(tmp_path, capsys):
    p = _cfg(tmp_path, "samples: 3\nseed: 1\nhorizon: 1\ndraws: {theta: {dist: uniform}}\n")
    assert main(["campaign", "--plant", str(PAPER), "--config", str(p), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "c.yaml:4" in err and "draws.theta.spread" in err and err.count("\n") == 1


def test_shipped_campaigns_validate():
    for name in ("paper_robustness.yaml", "paper_ts_sweep.yaml"):
        cfg = load_config(ROOT / "campaigns" / name)
        assert cfg.samples >= 1
    sweep = load_config(ROOT / "campaigns" / "paper_ts_sweep.yaml")
    assert {k for k, _ in sweep.sweep.parameters} == {"sample_period", "beta2.pinf"}
    assert len(design_points(sweep)) == 20 and sweep.cases == ("case2",)


# ----------------------------------------------------------------------------- draws

def test_draws_are_seeded_and_inside_the_funnels(tmp_path):
    cfg = load_config(_cfg(tmp_path, FAST))
    d = load_spec(PAPER).at_order(2)
    a = draw_sample(d, cfg, 0, 5, 0.002)
    assert a == draw_sample(d, cfg, 0, 5, 0.002)
    assert a != draw_sample(d, cfg, 0, 6, 0.002) and a != draw_sample(d, cfg, 1, 5, 0.002)
    for j in range(30):
        s = draw_sample(d, cfg, 0, j, None)
        ds = sample_design(d, s)
        z = initial_z(d.agents, list(s.yhat0), [0.0, 1.0], 2)      # y0 = sin t: y0(0) = 0, y0'(0) = 1
        assert all(abs(zbar_from_z(zi, d.lam)) < 0.5 * d.rho.p0 for zi in z)
        assert all(abs(x[0] - y[0]) < 0.5 * d.beta2.p0 for x, y in zip(s.x0, s.yhat0))
        for th, th0 in zip(s.theta, d.simulation.agents):
            assert abs(th[0] / th0.theta[0] - 1) <= 0.3
        assert ds.simulation.cases[0].g_source == s.g


def test_g_scale_keeps_the_sign_unless_both_signs(tmp_path):
    d = load_spec(PAPER).at_order(2)
    one = load_config(_cfg(tmp_path, "samples: 1\nseed: 1\nhorizon: 1\ndraws: {g: {family: scale, low: 0.5, "
                                     "high: 2}}\n", "a.yaml"))
    both = load_config(_cfg(tmp_path, "samples: 1\nseed: 1\nhorizon: 1\ndraws: {g: {family: scale, low: 0.5, "
                                      "high: 2, both_signs: true}}\n", "b.yaml"))
    signs_one = {float(draw_sample(d, one, 0, j, None).g[0].split("*")[0]) > 0 for j in range(20)}
    signs_both = {float(draw_sample(d, both, 0, j, None).g[0].split("*")[0]) > 0 for j in range(20)}
    assert signs_one == {True} and signs_both == {True, False}


def test_wilson_interval():
    lo, hi = wilson(8, 10)
    assert abs(lo - 0.4902) < 1e-3 and abs(hi - 0.9433) < 1e-3
    assert wilson(0, 0) == (0.0, 1.0)
    lo, hi = wilson(200, 200)
    assert hi == 1.0 and 0.98 < lo < 0.99


# ----------------------------------------------------------------------------- runs

def test_summary_and_figures(reference, tmp_path):
    out, rows = reference
    summary = write_report(out)
    assert summary["samples"] == 6 and 0 <= summary["held"] <= 6
    assert summary["hold_rate"] == summary["held"] / 6
    lo, hi = summary["wilson95"]
    assert lo <= summary["hold_rate"] <= hi
    assert len(summary["per_design"]) == 2
    assert json.loads((out / "summary.json").read_text())["samples"] == 6
    for fig in ("worst_ratios.png", "worst_sample.png"):
        assert (out / fig).stat().st_size > 1000
    worst = summary["worst"]["eps_over_beta2"]
    cmd = worst["replay"].split("  #")[0].split()
    assert cmd[:3] == ["synth", "simulate", "--plant"]
    # The replay spec is a valid spec with this sample's theta, g and initial conditions.
    spec = load_spec(cmd[3]).at_order(2)
    assert spec.simulation.cases[0].name == cmd[cmd.index("--case") + 1]
    assert cmd[cmd.index("--sample-period") + 1] == "0.002"


@pytest.mark.slow
def test_same_table_with_two_local_workers(reference, tmp_path):
    _out, rows = reference
    cfg = load_config(_cfg(tmp_path, FAST))
    run_campaign(PAPER, cfg, tmp_path / "two", workers=2, quiet=True)
    assert _outcomes(tmp_path / "two") == rows


@pytest.mark.slow
def test_local_cluster_equals_local_pool(reference, tmp_path):
    """Sampled and continuous mode: the same rows in this process, in a 2-worker pool and on Dask.

    Dask's nanny starts its workers with one BLAS thread, a local pool's workers have one per core:
    before the task set one thread itself, every continuous-mode row differed in its last bits.
    """
    distributed = pytest.importorskip("dask.distributed")
    _out, rows = reference
    cont = load_config(_cfg(tmp_path, CONTINUOUS, "cont.yaml"))
    run_campaign(PAPER, cont, tmp_path / "cont1", workers=1, quiet=True)
    run_campaign(PAPER, cont, tmp_path / "cont2", workers=2, quiet=True)
    cfg = load_config(_cfg(tmp_path, FAST))
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                                  silence_logs=40) as cluster:
        run = run_campaign(PAPER, cfg, tmp_path / "dask", scheduler=cluster.scheduler_address, quiet=True)
        crun = run_campaign(PAPER, cont, tmp_path / "cdask", scheduler=cluster.scheduler_address, quiet=True)
    assert run.ran == 6 and run.lost == 0 and crun.ran == 3 and crun.lost == 0
    assert _outcomes(tmp_path / "dask") == rows
    continuous = _outcomes(tmp_path / "cont1")
    assert _outcomes(tmp_path / "cont2") == continuous
    assert _outcomes(tmp_path / "cdask") == continuous


def test_a_sample_is_the_same_at_any_blas_thread_count(tmp_path):
    # The caller's BLAS thread count must not reach the row (it did: scipy's OpenBLAS factors
    # Radau's matrices in another order with two threads).
    from threadpoolctl import threadpool_limits

    from synth.campaign.run import plan
    from synth.campaign.task import run_sample
    pl = plan(PAPER, load_config(_cfg(tmp_path, CONTINUOUS)), samples=1)
    payload, draw = pl.payloads[0], pl.draws[0]
    got = []
    for n in (1, 2):
        with threadpool_limits(limits=n):
            got.append(run_sample(payload, draw, 0.1, keep_trajectory=False).outcome())
    assert got[0] == got[1]


def test_a_failing_sample_does_not_stop_the_campaign(tmp_path):
    # At Ts = 0.1 s the firmware is far too slow for these funnels: those samples fail, the rest run.
    cfg = load_config(_cfg(tmp_path, """\
        samples: 2
        seed: 3
        horizon: 0.2
        draws:
          initial: {fraction: 0.9}
        sweep:
          parameters:
            sample_period: [0.001, 0.1]
        """))
    run = run_campaign(PAPER, cfg, tmp_path / "out", workers=1, quiet=True)
    assert run.ran == 4
    s = Store(tmp_path / "out")
    rows = list(s.rows())
    s.close()
    slow = [r for r in rows if r.point == 1]
    assert slow and not any(r.held for r in slow)
    assert all(r.failure_kind and r.failure_agent and r.failure_time is not None for r in slow)
    summary = write_report(tmp_path / "out")
    assert summary["per_design"][1]["held"] == 0 and summary["samples"] == 4


def test_existing_campaign_needs_resume_and_the_same_study(reference, tmp_path):
    out, rows = reference
    cfg = load_config(_cfg(tmp_path, FAST))
    with pytest.raises(OutputError, match="--resume"):
        run_campaign(PAPER, cfg, out, workers=1, quiet=True)
    run = run_campaign(PAPER, cfg, out, workers=1, quiet=True, resume=True)
    assert run.ran == 0 and _outcomes(out) == rows              # nothing run or recorded twice
    other = load_config(_cfg(tmp_path, FAST.replace("seed: 11", "seed: 12"), "other.yaml"))
    with pytest.raises(OutputError, match="another config"):
        run_campaign(PAPER, other, out, workers=1, quiet=True, resume=True)


def test_noise_is_seeded(reference, tmp_path):
    # The reference rows with noise differ from the same draws without it (that they repeat exactly
    # is what the local/pool/LocalCluster comparisons check, on these same noisy rows).
    _out, rows = reference
    quiet = load_config(_cfg(tmp_path, FAST.replace("  noise: {sigma: 0.001}\n", "")))
    run_campaign(PAPER, quiet, tmp_path / "q", workers=1, quiet=True)
    q = _outcomes(tmp_path / "q")
    assert [r[9] for r in q] != [r[9] for r in rows]


@pytest.mark.slow
def test_kill_and_resume(reference, tmp_path):
    """SIGKILL a running campaign, resume it: every sample once, the same table as one clean run."""
    _out, rows = reference
    cfg_path = _cfg(tmp_path, FAST)
    out = tmp_path / "killed"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    cmd = [sys.executable, "-m", "synth.cli", "campaign", "--plant", str(PAPER), "--config", str(cfg_path),
           "--out", str(out), "--workers", "1", "--quiet"]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        stored = 0
        while time.monotonic() < deadline and proc.poll() is None:
            if (out / "campaign.sqlite").exists():
                try:
                    with sqlite3.connect(out / "campaign.sqlite") as db:
                        stored = db.execute("SELECT COUNT(*) FROM samples").fetchone()[0]
                except sqlite3.Error:
                    stored = 0
                if stored >= 2:
                    break
            time.sleep(0.05)
        assert proc.poll() is None, "the campaign ended before it could be killed"
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=120)
    s = Store(out)
    partial = len(s.done())
    s.close()
    assert 2 <= partial < 6
    run = run_campaign(PAPER, load_config(cfg_path), out, workers=1, quiet=True, resume=True)
    assert run.ran == 6 - partial
    assert _outcomes(out) == rows


def _children(pid: int) -> set[int]:
    """The pool workers of ``pid`` (its children but multiprocessing's resource tracker)."""
    kids = set()
    try:
        for task in Path(f"/proc/{pid}/task").iterdir():
            kids |= {int(k) for k in (task / "children").read_text().split()}
    except OSError:                         # it ended meanwhile
        return set()
    workers = set()
    for k in kids:
        try:
            if b"resource_tracker" not in Path(f"/proc/{k}/cmdline").read_bytes():
                workers.add(k)
        except OSError:
            pass
    return workers


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state not in ("Z", "X")          # a zombie no init has reaped yet is dead


@pytest.mark.skipif(not Path("/proc/self/task").exists() or not sys.platform.startswith("linux"),
                    reason="the pool workers die with their parent through Linux's PR_SET_PDEATHSIG")
@pytest.mark.slow
def test_pool_workers_die_with_a_killed_campaign(tmp_path):
    """SIGKILL only the campaign process (not its group): its pool workers must not run on."""
    cfg_path = _cfg(tmp_path, FAST.replace("samples: 3", "samples: 20"))
    out = tmp_path / "orphans"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    cmd = [sys.executable, "-m", "synth.cli", "campaign", "--plant", str(PAPER), "--config", str(cfg_path),
           "--out", str(out), "--workers", "2", "--quiet"]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    workers: set[int] = set()
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and proc.poll() is None:
            workers = _children(proc.pid)
            if len(workers) >= 2 and (out / "campaign.sqlite").exists():
                break
            time.sleep(0.05)
        assert proc.poll() is None and len(workers) >= 2, "the campaign ended before its pool was up"
        time.sleep(0.5)                     # the workers are in their samples
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=120)
        # A worker that had not yet reached its initializer when the campaign died (a spawned
        # worker imports synth first: seconds on a loaded machine) ends only once it gets there
        # and sees that its parent has gone. Wait for that, with a deadline a loaded machine meets.
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and any(_alive(w) for w in workers):
            time.sleep(0.1)
        assert not [w for w in workers if _alive(w)], "pool workers outlived the killed campaign"
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=120)
        for w in workers:
            if _alive(w):
                os.kill(w, signal.SIGKILL)


def test_cli_report_redraws_from_the_store(reference, tmp_path, capsys):
    out, _rows = reference
    (out / "worst_ratios.png").unlink(missing_ok=True)
    assert main(["campaign", "report", str(out)]) == 0
    assert (out / "worst_ratios.png").exists()
    assert "samples held" in capsys.readouterr().out


@pytest.mark.slow
def test_hold_rate_map_for_a_2d_sweep(tmp_path):
    cfg = load_config(_cfg(tmp_path, """\
        samples: 1
        seed: 5
        horizon: 0.05
        draws: {sample_period: 0.005}
        sweep:
          parameters:
            sample_period: [0.001, 0.025]
            beta2.pinf: [0.03, 0.1]
        """))
    run_campaign(PAPER, cfg, tmp_path / "out", workers=1, quiet=True)
    write_report(tmp_path / "out")
    assert (tmp_path / "out" / "hold_rate_map.png").stat().st_size > 1000
    assert np.isfinite(json.loads((tmp_path / "out" / "summary.json").read_text())["hold_rate"])


def test_a_worker_refuses_a_design_it_renders_differently():
    from synth.campaign.task import DesignPayload, load_design
    from synth.errors import GenerationError
    payload = DesignPayload(point=0, spec_text=PAPER.read_text(), spec_name="paper.yaml", order=2,
                            backend="casadi", manifest_sha256="0" * 64)
    with pytest.raises(GenerationError, match="manifest"):
        load_design(payload)


def test_a_worker_refuses_a_design_point_it_would_integrate_otherwise(tmp_path, monkeypatch):
    """A Dask worker without SUNDIALS ran the default's Radau where the client's machine runs CVODE:
    the same seed gave other rows there. It refuses, as for another manifest."""
    from synth.campaign import task
    from synth.campaign.run import plan
    from synth.errors import GenerationError
    from synth.simulate.continuous import default_integrator
    continuous = load_config(_cfg(tmp_path, "samples: 1\nseed: 1\nhorizon: 0.05\nbackend: c\n", "cont.yaml"))
    (payload,) = plan(PAPER, continuous).payloads
    assert payload.integrator == default_integrator() and payload.integrator in ("CVODE", "Radau")
    sampled = load_config(_cfg(tmp_path, "samples: 1\nseed: 1\nhorizon: 0.05\nbackend: c\n"
                                         "draws: {sample_period: 0.002}\n", "sampled.yaml"))
    assert plan(PAPER, sampled).payloads[0].integrator == ""      # RK4 steps a sampled run: nothing to agree on
    other = "Radau" if payload.integrator == "CVODE" else "CVODE"
    monkeypatch.setattr(task, "_LOADED", {})
    monkeypatch.setattr(task, "default_integrator", lambda: other)
    with pytest.raises(GenerationError, match=f"with {other}, the client with {payload.integrator}.*libsundials-dev"):
        task.load_design(payload)
    monkeypatch.setattr(task, "default_integrator", lambda: payload.integrator)
    assert task.load_design(payload)[0].name == "paper"
    # Checked on every call, not only when the design is first loaded (a worker outlives a campaign).
    monkeypatch.setattr(task, "default_integrator", lambda: other)
    with pytest.raises(GenerationError, match="libsundials-dev"):
        task.load_design(payload)


def test_workers_must_be_positive(tmp_path):
    cfg = load_config(_cfg(tmp_path, FAST))
    with pytest.raises(SpecError, match="--workers"):
        run_campaign(PAPER, cfg, tmp_path / "o", workers=0, quiet=True)


def test_random_sweep_draws_points_in_range_and_from_lists(tmp_path):
    cfg = load_config(_cfg(tmp_path, """\
        samples: 1
        seed: 9
        horizon: 0.1
        sweep:
          mode: random
          points: 6
          parameters:
            beta2.pinf: {low: 0.02, high: 0.2}
            u_max: [50, 100]
            nussbaum: ["exp(chi**2)*sin(pi*chi/2)", "chi**2*cos(chi)"]
        """))
    pts = design_points(cfg)
    assert len(pts) == 6 and pts == design_points(cfg)
    assert all(0.02 <= p["beta2.pinf"] <= 0.2 and p["u_max"] in (50, 100) for p in pts)
    assert {p["nussbaum"] for p in pts} <= {"exp(chi**2)*sin(pi*chi/2)", "chi**2*cos(chi)"}
    grid = load_config(_cfg(tmp_path, "samples: 1\nseed: 1\nhorizon: 1\nsweep: {parameters: {u_max: [50, 100], "
                                      "lambda: [2, 3, 4]}}\n", "g.yaml"))
    assert len(design_points(grid)) == 6


def test_a_bad_scheduler_address_is_one_line_and_leaves_no_campaign(tmp_path, capsys):
    rc = main(["campaign", "--plant", str(PAPER), "--config", str(_cfg(tmp_path, FAST)),
                   "--scheduler", "nonsense", "--out", str(tmp_path / "out"), "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2 and "--scheduler" in err and "tcp://HOST:PORT" in err and err.count("\n") == 1, err
    assert not (tmp_path / "out").exists()
