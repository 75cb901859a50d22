"""synth tune: TUNE.yaml's refusals, the parameter table, the constraints, a tiny search end to end
(tuned.yaml reproduces the best trial), reproducibility, the atomic folder and Ctrl-C."""

from __future__ import annotations

import fcntl
import json
import math
import os
import pty
import re
import select
import signal
import struct
import subprocess
import sys
import termios
import time
from pathlib import Path

import pytest
import yaml

from synth import cli
from synth.campaign.draws import design_from_data, plain
from synth.spec.yamlio import load_yaml
from synth.tune import load_tune_config, tune
from synth.tune.params import all_tunables, tunables_of
from synth.tune.score import score
from synth.tune.search import apply_factors
from synth.tune.task import RunResult

ROOT = Path(__file__).resolve().parents[1]
TF = ROOT / "specs" / "compare" / "tuning-functions.yaml"
CF = ROOT / "specs" / "compare" / "command-filtered.yaml"
HORIZON = 0.3           # short: a trial's outcome, not the study's, is under test
FAST = "backend: casadi\nbatch: 2\nmax_steps: 5000\n"


def _config(tmp: Path, text: str, name: str = "tune.yaml") -> Path:
    p = tmp / name
    p.write_text(text)
    return p


def _refused(capsys, argv) -> str:
    assert cli.main(["tune", *map(str, argv)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    return err


@pytest.mark.parametrize("text, field, words", [
    ("trails: 3\n", "'trails'", "did you mean 'trials'?"),
    ("parameters: {cc: {}}\n", "'parameters.cc'", "did you mean 'c'?"),
    ("parameters: {c: {low: 0.1, hihg: 3}}\n", "'parameters.c.hihg'", "did you mean 'high'?"),
    ("parameters: {c: {low: 2}}\n", "'parameters.c.low'", "must be at most 1"),
    ("parameters: {gamma: {high: 0.5}}\n", "'parameters.gamma.high'", "must be >= 1"),
    ("objective: {ies: 1}\n", "'objective.ies'", "did you mean 'ise'?"),
    ("objective: {ise: 0}\n", "'objective'", "at least one weight above 0"),
    ("trials: 0\n", "'trials'", "must be in 1..100000"),
    ("backend: fortran\n", "'backend'", "is not one of c, casadi"),
    ("parameters: {rho.pinf: {}}\n", "'parameters.rho.pinf'", "unknown key"),
    ("parameters: {law.omega_n: {}}\n", "'parameters.law.omega_n'", "has no law.omega_n"),
    ("parameters: {law.c_lambda: {}}\n", "'parameters.law.c_lambda'", "has no law.c_lambda"),
    ("parameters: {law.direction: {}}\n", "'parameters.law.direction'", "unknown key"),
])
def test_a_bad_config_is_refused_in_one_line_naming_the_key(tmp_path, capsys, text, field, words):
    cfg = _config(tmp_path, text)
    err = _refused(capsys, ["--plant", TF, "--config", cfg, "--out", tmp_path / "o"])
    assert f"field {field}" in err and words in err, err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("option, value", [("--trials", "0"), ("--seed", "-1"), ("--horizon", "-2"),
                                           ("--workers", "0")])
def test_a_bad_option_is_refused_in_one_line_naming_it(tmp_path, capsys, option, value):
    err = _refused(capsys, ["--plant", TF, option, value, "--out", tmp_path / "o"])
    assert option in err or "horizon" in err, err
    assert not (tmp_path / "o").exists()


def test_a_bad_case_and_a_foreign_out_folder_are_refused_before_any_trial(tmp_path, capsys):
    err = _refused(capsys, ["--plant", TF, "--case", "case9", "--out", tmp_path / "o"])
    assert "--case" in err and "case9" in err
    foreign = tmp_path / "mine"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("keep")
    err = _refused(capsys, ["--plant", TF, "--out", foreign])
    assert "did not write" in err and (foreign / "notes.txt").read_text() == "keep"


def test_the_table_never_holds_a_funnel_and_finds_a_familys_own_parameters():
    names = set(all_tunables())
    assert not any(n.startswith(("rho", "beta", "lambda", "iota", "performance")) for n in names)
    tf = plain(load_yaml(TF)[0])
    cf = plain(load_yaml(CF)[0])
    assert [t.name for t in tunables_of(tf)] == ["c", "gamma", "filter_c"]
    assert {"law.omega_n", "law.zeta"} <= {t.name for t in tunables_of(cf)}
    data = apply_factors(cf, [("c", 2.0), ("gamma", 3.0), ("filter_c", 0.5), ("law.omega_n", 0.1)])
    assert data["performance"] == cf["performance"]
    assert data["agents"][1]["c"] == [4.0, 4.0] and data["agents"][0]["gamma"] == 1.5
    assert data["agents"][0]["filter_c"] == 2.0
    assert data["law"] == {"family": "command-filtered", "omega_n": 5.0}     # the family's default x 0.1
    design_from_data(data, "cf.yaml", None)                                   # still a valid spec


def test_a_gain_the_laws_mapping_gives_is_tunable_without_a_table_entry():
    # A saturation strategy's gain (issue 24's c_lambda) written in law: is found from the spec's data;
    # the strategy's name, a known sign and the step funnels are not gains.
    data = {"agents": [{"c": [1.0], "gamma": 1.0, "filter_c": 4.0}],
            "law": {"family": "paper", "saturation": "auxiliary", "c_lambda": 2.0, "direction": 1}}
    names = [t.name for t in tunables_of(data)]
    assert names == ["c", "gamma", "filter_c", "law.c_lambda"]
    assert apply_factors(data, [("law.c_lambda", 3.0)])["law"]["c_lambda"] == 6.0


def test_a_full_gamma_matrix_is_scaled_entry_by_entry():
    data = {"agents": [{"gamma": [[2.0, 0.5], [0.5, 1.0]]}]}
    assert apply_factors(data, [("gamma", 2.0)])["agents"][0]["gamma"] == [[4.0, 1.0], [1.0, 2.0]]


def _run(held=True, ratio=0.5, frac=1.0, cmd=10.0, ise=1.0):
    return RunResult(trial=0, index=0, label="case1", held=held, failure=None if held else "x",
                     worst_ratio=ratio, simulated_fraction=frac, peak_command=cmd,
                     metrics=(("ise", ise), ("rms_u", 2.0), ("peak_u", cmd), ("tv_u", 3.0)))


def test_the_constraints_are_the_worst_run_and_the_limit_counts_unless_the_law_is_limit_aware():
    w = (("ise", 1.0), ("peak_u", 0.1))
    s = score([_run(), _run(ratio=0.9, ise=2.0)], w, None, False)
    assert s.feasible and s.objective == pytest.approx(2.0 + 1.0)
    s = score([_run(), _run(held=False, ratio=1.5)], w, None, False)
    assert not s.feasible and s.constraints[0] == pytest.approx(0.5)
    s = score([_run(held=False, frac=0.25)], w, None, False)
    assert s.constraints[1] == pytest.approx(0.75) and not s.feasible
    s = score([_run(cmd=150.0)], w, 100.0, False)
    assert not s.feasible and s.constraints[2] == pytest.approx(0.5) and "u_max" in s.failure
    assert score([_run(cmd=150.0)], w, 100.0, True).feasible


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("tune")
    cfg = load_tune_config(_config(tmp, FAST + "trials: 4\n"))
    out = tmp / "out"
    r = tune(TF, cfg, out, case="case1", horizon=HORIZON, workers=1)
    return r, out


def test_a_tiny_search_writes_the_four_files_with_every_trial(tiny):
    r, out = tiny
    assert sorted(p.name for p in out.iterdir()) == ["convergence.png", "tune.json", "tune.md", "tuned.yaml"]
    doc = json.loads((out / "tune.json").read_text())
    assert doc["trials_run"] == 4 and [t["number"] for t in doc["trials"]] == [0, 1, 2, 3]
    assert doc["baseline"]["params"] == {"c": 1.0, "gamma": 1.0, "filter_c": 1.0}
    for t in doc["trials"]:
        assert {"params", "objective", "held", "failure", "constraints", "runs"} <= set(t)
    assert doc["best"]["number"] in {t["number"] for t in doc["trials"]}
    assert r.exit_status == (0 if doc["best"]["feasible"] else 1)
    assert not [p for p in out.parent.iterdir() if p.name.startswith(".out.synth-new")]


def test_tuned_yaml_is_a_valid_spec_that_reproduces_the_best_trial(tiny, tmp_path, capsys):
    r, out = tiny
    doc = json.loads((out / "tune.json").read_text())
    tuned = yaml.safe_load((out / "tuned.yaml").read_text())
    spec = yaml.safe_load(TF.read_text())
    assert tuned["performance"] == spec["performance"]
    factor = doc["best"]["params"]["c"]
    assert tuned["agents"][1]["c"][0] == pytest.approx(spec["agents"][1]["c"][0] * factor, rel=1e-5)
    rc = cli.main(["simulate", "--plant", str(out / "tuned.yaml"), "--case", "case1", "--horizon", str(HORIZON),
                   "--quiet", "--no-figures", "--out", str(tmp_path / "sim")])
    capsys.readouterr()
    assert rc == (0 if doc["best"]["held"] else 1)
    summary = json.loads((tmp_path / "sim" / "summary.json").read_text())
    assert summary is not None


def _trials(doc):
    return [(t["number"], t["params"], t["objective"], t["held"]) for t in doc["trials"]]


def test_one_seed_gives_one_result(tiny, tmp_path):
    r, _ = tiny
    cfg = load_tune_config(_config(tmp_path, FAST + "trials: 4\n"))
    again = tune(TF, cfg, None, case="case1", horizon=HORIZON, workers=1)
    assert _trials(again.doc) == _trials(r.doc) and again.doc["best"] == r.doc["best"]
    other = tune(TF, cfg, None, case="case1", horizon=HORIZON, workers=1, seed=1, trials=3)
    assert [t["params"] for t in other.doc["trials"][1:]] != [t["params"] for t in r.doc["trials"][1:3]]


@pytest.mark.slow
def test_one_seed_gives_one_result_on_two_workers(tiny, tmp_path):
    # The batch runs in parallel and finishes in any order; it is told in trial order.
    r, _ = tiny
    cfg = load_tune_config(_config(tmp_path, FAST + "trials: 4\n"))
    again = tune(TF, cfg, None, case="case1", horizon=HORIZON, workers=2)
    assert _trials(again.doc) == _trials(r.doc) and again.doc["best"]["params"] == r.doc["best"]["params"]


def test_a_search_that_finds_no_feasible_design_exits_1_with_the_best_infeasible_one(tmp_path, capsys):
    # A horizon the baseline cannot hold with c at most 1.01 of the spec's: case 1's eps leaves beta_2.
    cfg = _config(tmp_path, FAST + "trials: 2\nparameters: {c: {low: 0.99, high: 1.01}}\n")
    rc = cli.main(["tune", "--plant", str(TF), "--case", "case1", "--config", str(cfg), "--horizon", "2",
                   "--workers", "1", "--quiet", "--out", str(tmp_path / "o")])
    out = capsys.readouterr().out
    doc = json.loads((tmp_path / "o" / "tune.json").read_text())
    assert rc == 1 and not doc["best"]["feasible"] and doc["best"]["failure"]
    assert "does not hold" in out and "NOT hold" in (tmp_path / "o" / "tuned.yaml").read_text()


@pytest.mark.slow
def test_ctrl_c_keeps_the_best_so_far(tmp_path):
    cfg = _config(tmp_path, "backend: casadi\nbatch: 1\ntrials: 500\n")
    out = tmp_path / "o"
    synth = str(Path(sys.executable).with_name("synth"))
    # stderr on a terminal (a pty): the progress bar, drawn only there, counts the trials told.
    master, slave = pty.openpty()
    # a pty starts 0 columns wide, and tqdm draws nothing in 0 columns
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 120, 0, 0))
    proc = subprocess.Popen([synth, "tune", "--plant", str(TF), "--case", "case1",
                             "--config", str(cfg), "--horizon", "0.2", "--workers", "1", "--out", str(out)],
                            stdout=subprocess.DEVNULL, stderr=slave, cwd=tmp_path)
    os.close(slave)
    err = ""

    def read(wait: float) -> str:
        chunks = []
        while select.select([master], [], [], wait)[0]:
            try:
                data = os.read(master, 65536)
            except OSError:                 # the pty closed: the process ended
                break
            if not data:
                break
            chunks.append(data.decode(errors="replace"))
            wait = 0
        return "".join(chunks)

    try:
        deadline = time.monotonic() + 600         # generous: a loaded machine
        # 4 trials' runs done (the 4th may not be told when the signal lands), then Ctrl-C.
        while time.monotonic() < deadline and not re.search(r"\b([4-9]|\d\d+)/500\b", err):
            assert proc.poll() is None, err
            err += read(0.2)
        proc.send_signal(signal.SIGINT)
        end = time.monotonic() + 600
        while proc.poll() is None and time.monotonic() < end:
            err += read(0.2)
        proc.wait(timeout=60)
        err += read(0)
    finally:
        if proc.poll() is None:             # a failed wait must not leave the search running
            proc.kill()
            proc.wait()
        os.close(master)
    assert proc.returncode == 130, err[-2000:]
    doc = json.loads((out / "tune.json").read_text())
    assert doc["interrupted"] and 3 <= doc["trials_run"] < 500
    assert doc["best"]["number"] < doc["trials_run"] and (out / "tuned.yaml").is_file()
    assert "holds the best so far" in err and "Traceback" not in err
    assert math.isfinite(doc["baseline"]["objective"])


@pytest.mark.slow
def test_compare_tune_tunes_every_law_with_the_same_budget(tmp_path, capsys):
    cfg = _config(tmp_path, FAST)
    out = tmp_path / "cmp"
    rc = cli.main(["compare", str(TF), str(CF), "--case", "case1", "--horizon", str(HORIZON), "--host-only",
                   "--quiet", "--tune", "--trials", "3", "--tune-config", str(cfg), "--workers", "1",
                   "--out", str(out)])
    capsys.readouterr()
    assert rc == 0
    doc = json.loads((out / "compare.json").read_text())
    assert set(doc["tune"]) == {"tuning-functions", "command-filtered"}
    assert {t["trials"] for t in doc["tune"].values()} == {3}
    assert "law.omega_n" in doc["tune"]["command-filtered"]["params"]
    for law in doc["tune"]:
        tuned = yaml.safe_load((out / f"tuned_{law}.yaml").read_text())
        spec = yaml.safe_load((TF if law == "tuning-functions" else CF).read_text())
        assert tuned["performance"] == spec["performance"]
    assert "Tuned first by synth tune" in (out / "compare.md").read_text()


def test_compare_refuses_tune_options_without_tune(tmp_path, capsys):
    assert cli.main(["compare", str(TF), "--trials", "3", "--out", str(tmp_path / "c")]) == 2
    assert "--tune" in capsys.readouterr().err


ROBUST = """samples: 2
seed: 3
horizon: 0.2
draws:
  theta: {dist: uniform, spread: 0.2}
  initial: {fraction: 0.3}
"""


def test_robust_runs_every_sample_of_the_campaigns_draws_in_every_trial(tmp_path):
    (tmp_path / "robust.yaml").write_text(ROBUST)
    cfg = load_tune_config(_config(tmp_path, FAST + "trials: 2\nrobust: robust.yaml\n"))
    r = tune(TF, cfg, None, case="case1", horizon=HORIZON, workers=1)
    assert r.doc is not None and r.doc["samples"] == 2 and r.doc["robust"] == "robust.yaml"
    for t in r.doc["trials"]:
        labels = [run["label"] for run in t["runs"]]
        assert labels[0] == "case1" and len(labels) == 3
        assert all(re.fullmatch(rf"sample {j} \(case[12]\)", lab) for j, lab in enumerate(labels[1:]))
    # The same samples in every trial: the draws depend on the campaign's seed and the index only.
    assert len({tuple(run["label"] for run in t["runs"]) for t in r.doc["trials"]}) == 1


def test_a_robust_campaign_with_a_sweep_or_a_missing_file_is_refused(tmp_path, capsys):
    (tmp_path / "robust.yaml").write_text(ROBUST + "sweep: {parameters: {c: [1, 2]}}\n")
    cfg = _config(tmp_path, "robust: robust.yaml\n")
    err = _refused(capsys, ["--plant", TF, "--config", cfg, "--out", tmp_path / "o"])
    assert "robust.yaml" in err and "sweep" in err
    cfg = _config(tmp_path, "robust: nowhere.yaml\n", "t2.yaml")
    err = _refused(capsys, ["--plant", TF, "--config", cfg, "--out", tmp_path / "o"])
    assert "nowhere.yaml" in err


def test_a_config_case_the_spec_lacks_is_refused_naming_the_config(tmp_path, capsys):
    cfg = _config(tmp_path, "cases: [case1, case7]\n")
    err = _refused(capsys, ["--plant", TF, "--config", cfg, "--out", tmp_path / "o"])
    assert "field 'cases'" in err and "case7" in err and "tune.yaml" in err


@pytest.mark.slow
def test_a_search_on_dask_gives_the_local_result(tiny):
    distributed = pytest.importorskip("distributed")
    r, _ = tiny
    cfg = load_tune_config(None)
    from dataclasses import replace
    cfg = replace(cfg, backend="casadi", batch=2, max_steps=5000, trials=2)      # one batch, on two workers
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                                  silence_logs=40) as cluster:
        again = tune(TF, cfg, None, case="case1", horizon=HORIZON, scheduler=cluster.scheduler_address)
    assert _trials(again.doc) == _trials(r.doc)[:2]


@pytest.mark.slow
def test_a_search_finds_a_design_that_holds_where_the_specs_gains_do_not(tmp_path, capsys):
    # Case 1 over 2 s: the spec's gains leave beta_2 (max ratio 1.17); larger c hold it.
    cfg = _config(tmp_path, FAST + "trials: 4\nparameters: {c: {low: 0.9, high: 10}}\n")
    out = tmp_path / "o"
    rc = cli.main(["tune", "--plant", str(TF), "--case", "case1", "--config", str(cfg), "--horizon", "2",
                   "--workers", "1", "--quiet", "--out", str(out)])
    capsys.readouterr()
    doc = json.loads((out / "tune.json").read_text())
    assert rc == 0 and not doc["baseline"]["held"] and doc["best"]["held"] and doc["best"]["feasible"]
    assert doc["best"]["params"]["c"] > 1
    # The tuned spec holds under synth simulate, through the generated C (the search ran CasADi).
    rc = cli.main(["simulate", "--plant", str(out / "tuned.yaml"), "--case", "case1", "--horizon", "2", "--quiet",
                   "--no-figures", "--out", str(tmp_path / "sim")])
    capsys.readouterr()
    assert rc == 0


def test_a_second_search_replaces_the_folder_whole(tmp_path):
    cfg = load_tune_config(_config(tmp_path, FAST))
    out = tmp_path / "o"
    tune(TF, cfg, out, case="case1", horizon=HORIZON, workers=1, trials=3)
    first = (out / "tune.json").read_text()
    tune(TF, cfg, out, case="case1", horizon=HORIZON, workers=1, trials=2)
    assert json.loads((out / "tune.json").read_text())["trials_run"] == 2 and (out / "tune.json").read_text() != first
    assert sorted(p.name for p in out.iterdir()) == ["convergence.png", "tune.json", "tune.md", "tuned.yaml"]
    # Nothing of either run is left beside it: the staging folders are gone, the lock file is synth's own.
    assert sorted(p.name for p in tmp_path.iterdir()) == [".o.synth-lock", "o", "tune.yaml"]


def test_without_a_feasible_trial_the_best_is_the_one_that_ran_furthest():
    """A run that crashed at once misses the horizon (violation about 1); a full run whose error is
    16 beta_2 violates the funnel by 15. The full run is nearer to a design that holds: ranked by
    total violation alone, the crash was taken, and compare --tune compared it."""
    from synth.tune.score import Score
    from synth.tune.search import Trial, best_of

    def trial(number, funnel, horizon):
        return Trial(number=number, factors=(), spec_text="", runs=(),
                     score=Score(objective=None, constraints=(funnel, horizon, -1.0), held=False, failure="x"))

    full, crash = trial(0, 15.0, 0.0), trial(1, 0.0, 0.998)
    assert best_of([full, crash]) is full and best_of([crash, full]) is full
    nearer = trial(2, 0.5, 0.0)
    assert best_of([full, crash, nearer]) is nearer


def test_the_auxiliary_systems_pole_is_tuned_by_default():
    data = plain(load_yaml(TF)[0])
    assert "law.c_lambda" not in {t.name for t in tunables_of(data)}
    data["u_max"] = 100.0
    data["law"] = {"family": "tuning-functions", "saturation": "auxiliary"}
    found = {t.name: t for t in tunables_of(data)}
    assert "law.c_lambda" in found
    found["law.c_lambda"].apply(data, 2.0)
    assert data["law"]["c_lambda"] == 4.0            # twice the default 2
    design_from_data(data, "tf.yaml", None)          # still a valid spec
    data["law"] = {"family": "command-filtered", "saturation": "auxiliary"}
    assert "law.c_lambda" not in {t.name for t in tunables_of(data)}
