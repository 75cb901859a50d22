"""The figures drawn in worker processes (synth.simulate.figure_pool): the same bytes as the
figures drawn in the run's own process, in the staging folder before the rename, every worker
ended with the run, and a failure in a worker one line (not a hang)."""

from __future__ import annotations

import dataclasses
import multiprocessing
import os
import re
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from synth.errors import OutputError
from synth.simulate import simulate
from synth.simulate.figure_pool import FigurePool

SPEC = Path(__file__).resolve().parents[1] / "specs" / "paper.yaml"


@pytest.fixture(scope="module")
def pooled(tmp_path_factory):
    """One tiny run with figures through the pool: its result and folder."""
    out = tmp_path_factory.mktemp("pooled") / "r"
    return simulate(SPEC, case="case1", horizon=0.02, quiet=True, out=out), out


def test_pooled_figures_are_the_bytes_drawn_in_process(pooled, tmp_path):
    result, out = pooled
    from synth.simulate.figure_marks import marks_of
    from synth.simulate.figures import filter_figure
    from synth.spec.model import load_spec
    names = sorted(p.name for p in out.glob("*.png"))
    assert names == ["case1_controller.png", "case1_filter.png", "case1_states.png"]
    # One figure drawn here, as write_results(figures=True) draws it without a pool.
    filter_figure(result.cases[0], result.agents, tmp_path / "f.png", True, marks_of(load_spec(SPEC).at_order(None)))
    assert (out / "case1_filter.png").read_bytes() == (tmp_path / "f.png").read_bytes()
    assert (out / "summary.json").is_file()


def test_figures_no_worker_started_are_drawn_by_the_run_with_the_same_bytes(pooled, monkeypatch):
    """The run draws what the workers have not started, beside them; each figure's bytes are those
    of a drawing in this process, wherever it was drawn (this process drew figures before the
    pool forked: the workers must not share its font objects, which failed with FreeType's
    "invalid outline")."""
    from synth.simulate import figure_pool
    from synth.simulate.figure_marks import marks_of
    from synth.spec.model import load_spec
    result, _ = pooled
    here = []
    real = figure_pool._here
    monkeypatch.setattr(figure_pool, "_here", lambda name, args: here.append(name) or real(name, args))
    marks = marks_of(load_spec(SPEC).at_order(None))
    case = result.cases[0]
    figure_pool.draw_png("states", case, result.agents, True, marks, case.trajectory["x"].shape[2])
    with FigurePool() as pool:
        for name in ("one", "two", "three"):
            pool.submit(dataclasses.replace(case, case=name), result.agents, True, marks)
        pngs = pool.collect(deadline=120)
        args = {name: a for name, (_, a) in pool._due.items()}
    assert here and len(here) < len(pngs), here           # some drawn here, some by the workers
    assert {name: figure_pool.draw_png(*args[name]) == png for name, png in pngs.items()} == dict.fromkeys(pngs, True)


def test_the_run_ends_its_figure_workers(pooled):
    assert multiprocessing.active_children() == []


def test_a_figure_that_fails_in_its_worker_is_one_line():
    bad = SimpleNamespace(case="c", trajectory={"x": np.zeros((3, 1, 2))})     # no t, no signals
    with FigurePool() as pool:
        pool.submit(bad, ("a",), False, None)
        with pytest.raises(OutputError) as err:
            pool.collect(deadline=120)
    message = str(err.value)
    assert "\n" not in message
    # a worker's figure or one the run drew itself (synth.simulate.figure_pool.FigurePool.collect)
    assert re.match(r"the figure c_(controller|filter|states)\.png could not be drawn: AttributeError: ", message)
    assert multiprocessing.active_children() == []


def test_a_figure_worker_that_dies_is_one_line():
    with FigurePool() as pool:
        pool._due["c_filter.png"] = (pool._pool.submit(os._exit, 3), ())
        with pytest.raises(OutputError, match=r"^the figure c_filter.png could not be drawn: its worker process "
                                              r"died; run again, or with --no-figures$"):
            pool.collect(deadline=120)


def test_no_pool_without_figures_or_folder(monkeypatch, tmp_path):
    import synth.simulate.run as run

    def refuse():
        raise AssertionError("a pool was started")
    monkeypatch.setattr(run, "FigurePool", refuse)
    simulate(SPEC, case="case1", horizon=0.02, quiet=True, out=tmp_path / "r", figures=False)
    simulate(SPEC, case="case1", horizon=0.02, quiet=True, out=None)
    assert not list((tmp_path / "r").glob("*.png"))


def _simulate_in_daemon(out: str) -> list[str]:
    simulate(SPEC, case="case1", horizon=0.02, quiet=True, out=out)
    return sorted(p.name for p in Path(out).glob("*.png"))


def test_a_daemonic_process_draws_its_figures_itself(tmp_path):
    """A multiprocessing.Pool worker may not start processes: its run draws in-process."""
    with multiprocessing.get_context("fork").Pool(1) as pool:
        names = pool.apply(_simulate_in_daemon, (str(tmp_path / "r"),))
    assert names == ["case1_controller.png", "case1_filter.png", "case1_states.png"]


@pytest.mark.parametrize(("cores", "expected"), [(1, 1), (2, 1), (3, 2), (8, 3), (None, 1)])
def test_the_pool_leaves_the_run_a_core(monkeypatch, cores, expected):
    # Each worker pays matplotlib's import and its first figures' layouts on its own: on two
    # cores a second worker cost CPU and, with the run on the other core, won no wall time.
    from synth.simulate import figure_pool
    monkeypatch.setattr(figure_pool.os, "cpu_count", lambda: cores)
    assert figure_pool.workers() == expected


def test_the_workers_start_with_the_runs_objects_frozen_and_the_run_does_not():
    # A worker's garbage collections would walk the whole heap it inherits (CasADi, SciPy, the
    # law) while it draws; the run's own collections stay as they were.
    import gc
    with FigurePool() as pool:
        pool.warm()
        assert gc.get_freeze_count() == 0
        assert pool._pool.submit(gc.get_freeze_count).result(timeout=120) > 10_000
