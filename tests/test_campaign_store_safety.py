"""A campaign folder and its store are input: hostile, corrupt or foreign ones are refused in one
line (exit 2), nothing is written outside the folder, no link is followed, no blob is expanded
past its cap, and a study past its budget is refused before anything runs."""

from __future__ import annotations

import io
import json
import os
import pickle
import shutil
import signal
import sqlite3
import subprocess
import sys
import textwrap
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

from synth.campaign import load_config, run_campaign, write_report
from synth.campaign.config import parse_config
from synth.campaign.run import plan
from synth.cli import main
from synth.errors import OutputError, SpecError
from synth.spec.yamlio import loads_yaml

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "specs" / "paper.yaml"

# Two sampled samples of 0.05 s: the smallest campaign that has a store, rows and trajectories.
TINY = """\
samples: 2
seed: 4
horizon: 0.05
draws:
  theta: {dist: uniform, spread: 0.3}
  initial: {fraction: 0.8}
  sample_period: 0.005
"""


def _cfg(tmp_path: Path, text: str = TINY, name: str = "c.yaml") -> Path:
    p = tmp_path / name
    p.write_text(textwrap.dedent(text))
    return p


@pytest.fixture(scope="module")
def built(tmp_path_factory) -> Path:
    """One real campaign folder; each test works on a copy."""
    tmp = tmp_path_factory.mktemp("store")
    run_campaign(PAPER, load_config(_cfg(tmp)), tmp / "camp", workers=1, quiet=True)
    return tmp / "camp"


@pytest.fixture()
def camp(built, tmp_path) -> Path:
    out = tmp_path / "camp"
    shutil.copytree(built, out, symlinks=True)
    return out


def _sql(folder: Path, *statements: tuple) -> None:
    db = sqlite3.connect(folder / "campaign.sqlite")
    try:
        for st in statements:
            db.execute(*st)
        db.commit()
    finally:
        db.close()


def _report(folder: Path, capsys) -> tuple[int, str]:
    rc = main(["campaign", "report", str(folder)])
    return rc, capsys.readouterr().err


def _one_line(rc: int, err: str, *words: str) -> None:
    assert rc == 2, err
    assert err.count("\n") == 1 and err.startswith("synth: error: "), err
    assert "Traceback" not in err
    for w in words:
        assert w in err, err


def _tree(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


# ----------------------------------------------------------------------------- item 13: --resume

def test_resume_never_writes_into_a_folder_without_a_campaign(tmp_path):
    cfg = load_config(_cfg(tmp_path))
    mine = tmp_path / "d"
    mine.mkdir()
    (mine / "summary.json").write_text('{"mine": 1}\n')
    with pytest.raises(OutputError, match="holds no campaign to resume"):
        run_campaign(PAPER, cfg, mine, workers=1, quiet=True, resume=True)
    assert _tree(mine) == {"summary.json": b'{"mine": 1}\n'}


@pytest.mark.slow
def test_resume_never_writes_into_a_simulate_results_folder(tmp_path, capsys):
    res = tmp_path / "results"
    assert main(["simulate", "--plant", str(PAPER), "--case", "case1", "--horizon", "0.05", "--sample-period",
                 "0.005", "--quiet", "--out", str(res)]) == 0
    before = _tree(res)
    rc = main(["campaign", "--plant", str(PAPER), "--config", str(_cfg(tmp_path)), "--out", str(res),
               "--workers", "1", "--quiet", "--resume"])
    _one_line(rc, capsys.readouterr().err, "holds no campaign")
    assert _tree(res) == before


# ----------------------------------------------------------------------------- item 14: traversal

def test_a_stored_sample_id_never_becomes_a_path(camp, capsys):
    _sql(camp, ("UPDATE samples SET j = '0/../../../victim' WHERE j = 0",))
    rc, err = _report(camp, capsys)
    _one_line(rc, err, "samples.j")
    assert not list(camp.parent.parent.rglob("victim*")) and not list(camp.parent.rglob("victim*"))


def test_replay_files_are_named_by_the_integers_of_the_sample_id(camp):
    summary = write_report(camp)
    for w in summary["worst"].values():
        path = Path(w["replay"].split()[3])
        assert path.parent == camp / "replay" and path.name == f"point{w['point']}_sample{w['sample']}.yaml"


# ----------------------------------------------------------------------------- item 15: links

def _user_db(tmp_path: Path) -> Path:
    user = tmp_path / "user.sqlite"
    db = sqlite3.connect(user)
    db.execute("CREATE TABLE mine (x INTEGER)")
    db.execute("INSERT INTO mine VALUES (1)")
    db.commit()
    db.close()
    return user


def test_a_store_linked_to_a_users_database_is_refused(tmp_path, capsys):
    user = _user_db(tmp_path)
    before = user.read_bytes()
    d = tmp_path / "d"
    d.mkdir()
    (d / "campaign.sqlite").symlink_to(user)
    rc, err = _report(d, capsys)
    _one_line(rc, err, "symbolic link")
    cfg = load_config(_cfg(tmp_path))
    with pytest.raises(OutputError, match="symbolic link"):
        run_campaign(PAPER, cfg, d, workers=1, quiet=True, resume=True)
    assert user.read_bytes() == before and not (tmp_path / "user.sqlite-wal").exists()


def test_a_dangling_store_link_creates_nothing(tmp_path):
    d = tmp_path / "d"
    d.mkdir()
    target = tmp_path / "elsewhere.sqlite"
    (d / "campaign.sqlite").symlink_to(target)
    with pytest.raises(OutputError, match="symbolic link"):
        run_campaign(PAPER, load_config(_cfg(tmp_path)), d, workers=1, quiet=True, resume=True)
    assert not os.path.lexists(target)


@pytest.mark.parametrize("name", ["replay", "summary.json", "campaign.sqlite-wal", "worst_ratios.png"])
def test_a_link_in_the_campaign_folder_is_refused(camp, tmp_path, capsys, name):
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (elsewhere / "keep.txt").write_text("mine\n")
    if (camp / name).is_dir():
        shutil.rmtree(camp / name)
    else:
        (camp / name).unlink(missing_ok=True)
    (camp / name).symlink_to(elsewhere / "keep.txt" if "." in name else elsewhere)
    rc, err = _report(camp, capsys)
    _one_line(rc, err, "symbolic link")
    assert _tree(elsewhere) == {"keep.txt": b"mine\n"}


# ----------------------------------------------------------------------------- item 18: zip bomb

def _npz(arrays: dict[str, np.ndarray]) -> bytes:
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    return buf.getvalue()


def _bomb(size: int) -> bytes:
    """A trajectory blob whose t.npy expands to ``size`` bytes of zeros (a few hundred kB stored)."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
        header = io.BytesIO()
        np.lib.format.write_array_header_1_0(header, {"descr": "<f8", "fortran_order": False,
                                                      "shape": (size // 8,)})
        with zf.open("t.npy", "w", force_zip64=True) as fh:
            fh.write(header.getvalue())
            chunk = bytes(1 << 20)
            for _ in range(size >> 20):
                fh.write(chunk)
        for k in ("e", "beta", "eps", "beta2", "zbar", "rho", "u", "chi"):
            zf.writestr(f"{k}.npy", _member(np.zeros((1, 1))))
    return buf.getvalue()


def _member(a: np.ndarray) -> bytes:
    b = io.BytesIO()
    np.save(b, a)
    return b.getvalue()


def test_a_zip_bomb_blob_is_refused_before_it_expands(camp, capsys):
    blob = _bomb(256 << 20)
    assert len(blob) < 2 << 20
    _sql(camp, ("UPDATE samples SET trajectory = ?", (blob,)))
    rc, err = _report(camp, capsys)
    _one_line(rc, err, "trajectory", "expands past")


# ----------------------------------------------------------------------------- item 19: budget

def _cli(args: list[str], timeout: float = 120) -> subprocess.CompletedProcess:
    """The CLI in a child: a study that would run for hours is killed at the deadline (a failure)."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([sys.executable, "-m", "synth.cli", *args], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, 9)
        proc.communicate()
        pytest.fail(f"synth {' '.join(args)} still ran after {timeout} s")
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, err)


@pytest.mark.slow
def test_a_study_past_the_simulation_budget_is_refused_with_its_size(tmp_path):
    periods = ", ".join(f"0.00{k}" for k in range(1, 10)) + ", 0.01"
    cfg = _cfg(tmp_path, f"samples: 1000000\nseed: 1\nhorizon: 0.1\nsweep:\n  parameters:\n"
                         f"    sample_period: [{periods}]\n")
    r = _cli(["campaign", "--plant", str(PAPER), "--config", str(cfg), "--out", str(tmp_path / "o"), "--quiet"])
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
    assert "1e+07 simulations" in r.stderr and "field 'samples'" in r.stderr and "--samples" in r.stderr
    assert not (tmp_path / "o").exists()


@pytest.mark.slow
def test_a_sweep_past_the_build_budget_is_refused_before_any_build(tmp_path):
    cfg = _cfg(tmp_path, "samples: 1\nseed: 1\nhorizon: 0.1\nsweep:\n  mode: random\n  points: 200\n"
                         "  parameters:\n    beta2.pinf: {low: 0.02, high: 0.2}\n")
    r = _cli(["campaign", "--plant", str(PAPER), "--config", str(cfg), "--out", str(tmp_path / "o"), "--quiet"])
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
    assert "200 distinct designs" in r.stderr and "sweep.parameters" in r.stderr


@pytest.mark.slow
def test_draws_are_made_lazily(tmp_path):
    # A million draws in memory took 0.85 GB and half an hour before the first sample.
    code = textwrap.dedent(f"""
        from synth.campaign import load_config
        from synth.campaign.run import plan
        pl = plan({str(PAPER)!r}, load_config({str(_cfg(tmp_path))!r}), samples=1_000_000)
        d = pl.draws[999_999]
        print(len(pl.draws), d.index, type(pl.draws).__name__)
        """)
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300,
                       env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert r.returncode == 0, r.stderr
    n, j, kind = r.stdout.split()
    assert (n, j) == ("1000000", "999999") and kind not in ("tuple", "list")


def test_draws_are_the_same_lazily(tmp_path):
    from synth.campaign.draws import draw_sample
    from synth.spec.model import load_spec
    cfg = load_config(_cfg(tmp_path))
    pl = plan(PAPER, cfg, samples=3)
    d = load_spec(PAPER).at_order(2)
    assert list(pl.draws) == [draw_sample(d, cfg, 0, j, 0.005) for j in range(3)] == pl.draws[0:3]


def test_more_workers_than_cores_are_refused(tmp_path):
    top = max(2, len(os.sched_getaffinity(0)))      # one per core (two on a one-core machine)
    with pytest.raises(SpecError, match=r"--workers .* cores.*MB"):
        run_campaign(PAPER, load_config(_cfg(tmp_path)), tmp_path / "o", workers=top + 1, quiet=True)
    assert not (tmp_path / "o").exists()


# ----------------------------------------------------------------------------- item 22

@pytest.mark.parametrize("ts", ["1", "1e-300"])
def test_a_sample_period_the_simulator_refuses_is_refused_by_the_config(ts):
    text = f"samples: 1\nseed: 1\nhorizon: 0.05\ndraws:\n  sample_period: {ts}\n"
    with pytest.raises(SpecError) as exc:
        parse_config(loads_yaml(text.encode(), "c.yaml"), "c.yaml")
    assert exc.value.field == "draws.sample_period" and exc.value.line == 5, str(exc.value)
    swept = f"samples: 1\nseed: 1\nhorizon: 0.05\nsweep:\n  parameters:\n    sample_period: [0.001, {ts}]\n"
    with pytest.raises(SpecError) as exc:
        parse_config(loads_yaml(swept.encode(), "c.yaml"), "c.yaml")
    assert exc.value.field == "sweep.parameters.sample_period" and exc.value.line == 6, str(exc.value)


def test_an_error_sample_does_not_break_the_report(camp, capsys):
    # An "error" sample has NaN ratios and peaks, which SQLite keeps as NULL.
    _sql(camp, ("UPDATE samples SET held = 0, failure_kind = 'error', peak_u = NULL, peak_chi = NULL, "
                "zbar_over_rho = NULL, delta_over_beta1 = NULL, eps_over_beta2 = NULL, e_over_beta = NULL, "
                "trajectory = NULL WHERE j = 0",))
    # A sample that could not run is an error, counted apart from the failures (and exit 1).
    assert main(["campaign", "report", str(camp)]) == 1, capsys.readouterr().err
    summary = json.loads((camp / "summary.json").read_text())
    assert summary["errors"] == 1 and "error" not in summary["failures"] and summary["peak_u"] > 0
    assert {w["sample"] for w in summary["worst"].values()} == {1}


# ----------------------------------------------------------------------------- item 23: hostile stores

def _v1(folder: Path) -> None:
    """A store of the previous format: one worst_agent per sample, no per-signal agents."""
    (folder / "campaign.sqlite").unlink()
    for side in ("-wal", "-shm"):
        (folder / f"campaign.sqlite{side}").unlink(missing_ok=True)
    db = sqlite3.connect(folder / "campaign.sqlite")
    db.executescript("""
        CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
        CREATE TABLE designs (point INTEGER PRIMARY KEY, params TEXT NOT NULL, spec TEXT NOT NULL, error TEXT);
        CREATE TABLE samples (point INTEGER NOT NULL, j INTEGER NOT NULL, seed INTEGER NOT NULL,
            params TEXT NOT NULL, held INTEGER NOT NULL, failure_kind TEXT, failure_agent TEXT,
            failure_time REAL, failure_signal TEXT, message TEXT, zbar_over_rho REAL, delta_over_beta1 REAL,
            eps_over_beta2 REAL, e_over_beta REAL, worst_agent TEXT, peak_u REAL, peak_chi REAL,
            wall_time REAL NOT NULL, trajectory BLOB, PRIMARY KEY (point, j));
        """)
    db.close()


def _replace_db(folder: Path, data: bytes) -> None:
    for side in ("", "-wal", "-shm"):
        (folder / f"campaign.sqlite{side}").unlink(missing_ok=True)
    (folder / "campaign.sqlite").write_bytes(data)


def _other_schema(folder: Path) -> None:
    _replace_db(folder, b"")
    db = sqlite3.connect(folder / "campaign.sqlite")
    db.execute("CREATE TABLE photos (id INTEGER, path TEXT)")
    db.commit()
    db.close()


HOSTILE = {
    "random bytes": (lambda d: _replace_db(d, os.urandom(4096)), "campaign.sqlite"),
    "another schema": (_other_schema, "tables are photos"),
    "an older format": (_v1, "older synth"),
    "non-numeric meta": (lambda d: _sql(d, ("UPDATE meta SET value = 'lots' WHERE key = 'samples'",)), "meta"),
    "meta horizon NaN": (lambda d: _sql(d, ("UPDATE meta SET value = 'nan' WHERE key = 'horizon'",)),
                         "meta.horizon"),
    "meta without points": (lambda d: _sql(d, ("DELETE FROM meta WHERE key = 'points'",)), "meta.points"),
    "spec name with a newline": (lambda d: _sql(d, ("UPDATE meta SET value = 'a\nsimulation: {}' "
                                                    "WHERE key = 'spec'",)), "meta.spec"),
    "params not JSON": (lambda d: _sql(d, ("UPDATE samples SET params = '{bad'",)), "is not JSON"),
    "params without keys": (lambda d: _sql(d, ("UPDATE samples SET params = '{}'",)), "params"),
    "params of other agents": (lambda d: _sql(d, ("UPDATE samples SET params = json_set(params, '$.theta', "
                                                  "json('[[1.0]]'), '$.x0', json('[[1.0, 0.0]]'), '$.yhat0', "
                                                  "json('[[1.0, 0.0]]'), '$.g', json('[\"1\"]'))",)),
                               "1 agents"),
    "an unknown point": (lambda d: _sql(d, ("UPDATE samples SET point = 7",)), "point 7"),
    "NaN in designs.params": (lambda d: _sql(d, ("UPDATE designs SET params = '{\"beta2.pinf\": NaN}'",)),
                              "designs"),
    "a spec that is not YAML": (lambda d: _sql(d, ("UPDATE designs SET spec = ': : :\n\t['",)), "spec"),
    "a spec with a tag": (lambda d: _sql(d, ("UPDATE designs SET spec = '!!python/object/apply:os.system "
                                             "[\"touch pwned\"]'",)), "spec"),
    "text in a REAL column": (lambda d: _sql(d, ("UPDATE samples SET zbar_over_rho = 'abc'",)), "zbar_over_rho"),
    "text as the sample index": (lambda d: _sql(d, ("UPDATE samples SET j = 'x' || j",)), "samples.j"),
    "a blob of garbage": (lambda d: _sql(d, ("UPDATE samples SET trajectory = ?", (os.urandom(300),))),
                          "trajectory"),
    "a pickle blob": (lambda d: _sql(d, ("UPDATE samples SET trajectory = ?",
                                         (pickle.dumps({"t": np.zeros(3)}),))), "trajectory"),
    "a keyless npz blob": (lambda d: _sql(d, ("UPDATE samples SET trajectory = ?", (_npz({}),))), "trajectory"),
    "an npz of other arrays": (lambda d: _sql(d, ("UPDATE samples SET trajectory = ?",
                                                  (_npz({"t": np.zeros(3)}),))), "trajectory"),
    "an object array blob": (lambda d: _sql(d, ("UPDATE samples SET trajectory = ?", (_bad_dtype(),))),
                             "float64"),
    # summary.json would name them as the agent that came closest to a funnel, or that failed
    "a signal's agent the spec lacks": (lambda d: _sql(d, ("UPDATE samples SET e_over_beta_agent = "
                                                           "'0/../../../victim'",)), "e_over_beta_agent"),
    "a failed agent the spec lacks": (lambda d: _sql(d, ("UPDATE samples SET held = 0, failure_kind = 'funnel', "
                                                         "failure_agent = 'nobody'",)), "failure_agent"),
    # a trigger runs on each row a resume inserts: this one would mark every sample held
    "a trigger": (lambda d: _sql(d, ("CREATE TRIGGER t AFTER INSERT ON samples BEGIN "
                                     "UPDATE samples SET held = 1; END",)), "trigger t"),
    "a view": (lambda d: _sql(d, ("CREATE VIEW v AS SELECT 1",)), "view v"),
    "list-valued sweep parameters": (lambda d: _sql(
        d, ("UPDATE designs SET params = '{\"u_max\": [1, 2], \"lambda\": [3]}'",),
        ("UPDATE meta SET value = '[{\"u_max\": [1, 2], \"lambda\": [3]}]' WHERE key = 'points'",)), "u_max"),
}


def _bad_dtype() -> bytes:
    arrays = {k: np.zeros((3, 1)) for k in ("e", "eps", "zbar", "u", "chi")}
    arrays.update({k: np.zeros(3) for k in ("beta", "beta2", "rho")})
    arrays["t"] = np.array(["a", "b", "c"])
    return _npz(arrays)


@pytest.mark.parametrize("name", sorted(HOSTILE))
def test_a_hostile_store_is_one_line_and_changes_nothing(camp, capsys, name):
    tamper, word = HOSTILE[name]
    tamper(camp)
    for f in ("summary.json", "worst_ratios.png", "worst_sample.png"):
        (camp / f).unlink(missing_ok=True)
    shutil.rmtree(camp / "replay", ignore_errors=True)
    before = _tree(camp)
    rc, err = _report(camp, capsys)
    _one_line(rc, err, word)
    assert not (camp / "summary.json").exists() and not (camp / "replay").exists()
    after = _tree(camp)
    assert after["campaign.sqlite"] == before["campaign.sqlite"]
    assert not (Path.cwd() / "pwned").exists()


def test_an_intact_copy_reports(camp, capsys):
    assert main(["campaign", "report", str(camp)]) == 0, capsys.readouterr().err


# ----------------------------------------------------------------------------- item 25: OS errors

@pytest.mark.slow
def test_out_that_is_a_file_or_cannot_be_made_is_one_line(tmp_path, capsys):
    f = tmp_path / "f"
    f.write_text("mine\n")
    cfg = str(_cfg(tmp_path))
    for out, word in ((f, "is a file, not a folder"), (f / "sub", "Not a directory"),
                      (Path("/proc/synth-campaign"), "cannot create")):
        rc = main(["campaign", "--plant", str(PAPER), "--config", cfg, "--out", str(out), "--workers", "1",
                   "--quiet"])
        _one_line(rc, capsys.readouterr().err, word)
    assert f.read_text() == "mine\n"


# ----------------------------------------------------------------------------- item 27: blame

def test_a_folder_named_campaign_sqlite_is_not_missing(tmp_path, capsys):
    (tmp_path / "d" / "campaign.sqlite").mkdir(parents=True)
    rc, err = _report(tmp_path / "d", capsys)
    _one_line(rc, err, "is a folder")
    assert "missing" not in err


def test_order_0_is_blamed_on_order_not_the_sweep(tmp_path, capsys):
    rc = main(["campaign", "--plant", str(PAPER), "--config", str(_cfg(tmp_path)), "--order", "0",
               "--out", str(tmp_path / "o"), "--quiet"])
    err = capsys.readouterr().err
    _one_line(rc, err, "--order")
    assert "sweep" not in err


def test_a_spec_error_is_blamed_on_the_spec_not_the_sweep(tmp_path, capsys):
    spec = tmp_path / "bad.yaml"
    spec.write_text(PAPER.read_text().replace("lambda: ", "lambda: -", 1))
    assert "lambda: -" in spec.read_text()
    cfg = _cfg(tmp_path, TINY + "sweep:\n  parameters:\n    u_max: [50, 100]\n")
    rc = main(["campaign", "--plant", str(spec), "--config", str(cfg), "--out", str(tmp_path / "o"), "--quiet"])
    err = capsys.readouterr().err
    _one_line(rc, err, "bad.yaml:", "lambda")
    assert "sweep" not in err


def test_an_unknown_case_names_its_line(tmp_path, capsys):
    cfg = _cfg(tmp_path, TINY + "cases: [nomnal]\n")
    rc = main(["campaign", "--plant", str(PAPER), "--config", str(cfg), "--out", str(tmp_path / "o"), "--quiet"])
    _one_line(rc, capsys.readouterr().err, "c.yaml:8", "'cases'", "nomnal")


# ----------------------------------------------------------------------------- item 3: per-signal agent

@pytest.mark.slow
def test_the_summary_names_each_signals_own_worst_agent(camp, tmp_path):
    """Replay each signal's worst sample: the agent the summary names has that signal's largest ratio."""
    summary = write_report(camp)
    named = {k: w["agent"] for k, w in summary["worst"].items()}
    assert len(set(named.values())) > 1, named      # else this campaign could not show the fault
    replayed: dict[str, dict] = {}
    for k, w in summary["worst"].items():
        cmd = w["replay"].split("  #")[0].split()
        if w["replay"] not in replayed:         # one simulation per sample, whichever signals it is worst in
            out = tmp_path / f"replay_{len(replayed)}"
            args = cmd[1:cmd.index("--out")] + ["--out", str(out), "--quiet"] + cmd[cmd.index("--out") + 2:]
            assert main(args) == 0
            replayed[w["replay"]] = json.loads((out / "summary.json").read_text())["cases"]
        agents = replayed[w["replay"]][cmd[cmd.index("--case") + 1]]["agents"]
        top = max(agents, key=lambda a: agents[a][k])
        assert named[k] == top, (k, {a: agents[a][k] for a in agents})
        assert abs(agents[top][k] - w["ratio"]) <= 1e-9 * max(1.0, w["ratio"])


# ----------------------------------------------------------------------------- item 21: SIGINT

def _children(pid: int) -> set[int]:
    kids: set[int] = set()
    try:
        for task in Path(f"/proc/{pid}/task").iterdir():
            kids |= {int(k) for k in (task / "children").read_text().split()}
    except OSError:
        return set()
    return {k for k in kids if _cmdline(k) and b"resource_tracker" not in _cmdline(k)}


def _cmdline(pid: int) -> bytes:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return b""


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state not in ("Z", "X")


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/task").exists(), reason="reads a process's children from /proc")
def test_sigint_to_the_campaign_alone_stops_its_pool_at_once(tmp_path):
    """``kill -INT PID`` (not the group) during a 2-worker campaign whose samples each run for
    minutes (10000 s continuous, to the step limit): it ends at once, its workers with it, exit
    130, and nothing is stored or written but the store itself. It waited for the queued samples."""
    cfg = _cfg(tmp_path, "samples: 6\nseed: 1\nhorizon: 10000\n")
    out = tmp_path / "o"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([sys.executable, "-m", "synth.cli", "campaign", "--plant", str(PAPER), "--config",
                             str(cfg), "--out", str(out), "--workers", "2", "--quiet"], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
    workers: set[int] = set()
    try:
        deadline = time.monotonic() + 180
        while time.monotonic() < deadline and proc.poll() is None:
            workers = _children(proc.pid)
            if len(workers) >= 2 and (out / "campaign.sqlite").exists():
                break
            time.sleep(0.05)
        assert proc.poll() is None and len(workers) >= 2, "the campaign ended before its pool was up"
        time.sleep(2.0)                         # the workers load the design and start their samples
        os.kill(proc.pid, signal.SIGINT)
        # A sample of this campaign runs for minutes: a campaign that waited for one misses this deadline.
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and (proc.poll() is None or any(_alive(w) for w in workers)):
            time.sleep(0.05)
        assert proc.poll() == 130, "the interrupted campaign did not end with its pool"
        assert not [w for w in workers if _alive(w)]
        assert b"interrupted" in proc.stderr.read()
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=30)
        for w in workers:
            if _alive(w):
                os.kill(w, signal.SIGKILL)
        proc.stderr.close()
    db = sqlite3.connect(out / "campaign.sqlite")
    assert db.execute("SELECT COUNT(*) FROM samples").fetchone()[0] == 0
    db.close()
    assert sorted(os.listdir(out)) <= ["campaign.sqlite", "campaign.sqlite-shm", "campaign.sqlite-wal"]
