"""Output for a user's own spec reads as theirs: the paper's figures and rounding are cited only
for the paper's example; the states figure (x_k, theta_hat) is written for every case."""

from __future__ import annotations

from pathlib import Path

import matplotlib.figure
import pytest

from synth.analysis import format_bounds, guaranteed_bounds
from synth.simulate import simulate
from synth.spec.model import as_design, loads_spec
from synth.spec.starter import starter_spec

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def titles(monkeypatch):
    seen: list[str] = []
    save = matplotlib.figure.Figure.savefig

    def record(fig, path, *args, **kwargs):
        seen.append(f"{Path(path).name}: {fig._suptitle.get_text() if fig._suptitle else ''}")
        return save(fig, path, *args, **kwargs)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", record)
    # The titles are seen in this process only: the figures are drawn here, not in the run's
    # figure workers (synth.simulate.figure_pool; tests/test_figure_pool.py holds that their
    # bytes are these).
    from synth.simulate import figure_pool
    monkeypatch.setattr(figure_pool, "usable", lambda: False)
    return seen


def test_bounds_cite_section_iv_only_for_the_paper() -> None:
    assert "Section IV" in format_bounds(guaranteed_bounds(as_design(ROOT / "specs" / "paper.yaml")))
    mine = loads_spec(starter_spec("mine"), "mine.yaml").at_order(None)
    text = format_bounds(guaranteed_bounds(mine))
    assert "paper" not in text and "Section IV" not in text


@pytest.mark.slow
def test_own_spec_figures_do_not_cite_the_paper(tmp_path: Path, titles) -> None:
    spec = tmp_path / "mine.yaml"
    spec.write_text(starter_spec("mine", agents=2))
    simulate(spec, horizon=1.0, quiet=True, out=tmp_path / "res")
    assert sorted(p.name for p in (tmp_path / "res").glob("*.png")) == [
        "mixed_controller.png", "mixed_filter.png", "mixed_states.png"]
    assert len(titles) == 3 and not any("paper" in t or "Fig" in t for t in titles), titles


@pytest.mark.slow
def test_paper_figures_cite_the_paper(tmp_path: Path, titles) -> None:
    simulate(ROOT / "specs" / "paper.yaml", case="case1", horizon=0.5, quiet=True, out=tmp_path / "res")
    assert any("cf. paper Fig. 3" in t for t in titles) and any("Figs. 4-5" in t for t in titles)
    assert (tmp_path / "res" / "case1_states.png").stat().st_size > 10_000
