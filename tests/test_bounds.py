"""Proposition 1 (eq. 42): the closed-form bounds, against the paper and against a simulation."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import synth
from synth.analysis.bounds import format_bounds, guaranteed_bounds, initial_omega, kappa

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "specs" / "paper.yaml"


@pytest.fixture(scope="module")
def paper():
    return guaranteed_bounds(synth.load_spec(PAPER).at_order())


def test_paper_sigma_min_and_initial_z(paper):
    assert paper.sigma_min == pytest.approx(0.41582338, abs=1e-8)
    assert paper.omega0 == pytest.approx((0.6,))            # max_i |z_i(0)|, agent 1
    assert paper.omega_bar == pytest.approx((2.57,))        # 0.6 + 1.97/(2 - 1)


def test_paper_coefficients_within_rounding(paper):
    # The paper prints sigma_min to four digits (0.4158) and its coefficients from that.
    assert paper.beta1.A == pytest.approx(12.3617, abs=1e-3)
    assert paper.beta1.B == pytest.approx(0.0722, abs=1e-4)
    assert paper.beta.A == pytest.approx(14.7317, abs=1e-3)
    assert paper.beta.B == pytest.approx(0.1022, abs=1e-4)


def test_paper_coefficients_to_the_printed_digit(paper):
    s = float(f"{paper.sigma_min:.4g}")
    assert s == 0.4158
    A1 = math.sqrt(paper.N) * paper.omega_bar[-1] / s
    B1 = math.sqrt(paper.N) * paper.rho.B / 2 / s          # rho_inf / lambda^(n-1), lambda = 2
    assert round(A1, 4) == 12.3617 and round(B1, 4) == 0.0722
    assert round(A1 + paper.beta2.A, 4) == 14.7317 and round(B1 + paper.beta2.B, 4) == 0.1022


def test_distributed_variant_uses_kappa(paper):
    assert paper.kappa == pytest.approx((3 / 4) ** 1.5 / 19)
    assert paper.kappa < paper.sigma_min
    ratio = paper.sigma_min / paper.kappa
    assert paper.beta1_distributed.A == pytest.approx(paper.beta1.A * ratio)
    assert paper.beta1_distributed.B == pytest.approx(paper.beta1.B * ratio)
    assert paper.beta_distributed.A == pytest.approx(paper.beta1_distributed.A + 2.37)


def _graph(A: np.ndarray, pinned: int) -> np.ndarray:
    b = np.zeros(len(A))
    b[pinned] = 1
    return np.diag(A.sum(1)) - A + np.diag(b)


@pytest.mark.parametrize("N", [2, 3, 5, 8])
def test_kappa_lower_bounds_sigma_min_on_random_undirected_01_graphs(N):
    """kappa(N) <= sigma_min(L + B) for 0/1 weights on undirected graphs with one pinned agent."""
    rng = np.random.default_rng(N)
    tested = 0
    for _ in range(200):
        A = np.triu((rng.random((N, N)) < rng.uniform(0.2, 0.9)).astype(float), 1)
        A = A + A.T
        s = np.linalg.svd(_graph(A, int(rng.integers(N))), compute_uv=False).min()
        if s > 1e-9:                       # a part not connected to the pinned agent is singular
            tested += 1
            assert kappa(N) <= s, (A, s)
    assert tested >= 100
    assert 0 < kappa(N) < 1


def test_kappa_is_not_a_lower_bound_on_every_directed_graph():
    """The paper's remark cites kappa for any graph with a spanning tree; for directed 0/1
    graphs it can exceed sigma_min (here N = 4, leader -> 1 -> 4 -> 2 -> 3), so the
    distributed variant of the bounds is only guaranteed on undirected graphs."""
    A = np.array([[0, 1, 1, 1], [0, 0, 1, 1], [0, 1, 0, 0], [1, 1, 1, 0]], dtype=float)
    s = np.linalg.svd(_graph(A, 0), compute_uv=False).min()
    assert s == pytest.approx(0.026912438, rel=1e-6)
    assert s < kappa(4) == pytest.approx((3 / 4) ** 1.5 / 19)


def test_format_names_both_variants(paper):
    text = format_bounds(paper)
    assert "beta_i1(t) = 12.3610 exp(-t) + 0.0721" in text
    assert "beta_i(t)  = 14.7310 exp(-t) + 0.1021" in text
    assert "kappa" in text and "sigma_min(L+B) = 0.41582" in text


def test_no_simulation_section_is_refused():
    text = PAPER.read_text().split("simulation:")[0]
    with pytest.raises(synth.SpecError, match="simulation"):
        guaranteed_bounds(synth.loads_spec(text, "nosim.yaml").at_order())


def test_bound_holds_along_a_filter_chain_n3():
    """For n = 3, drive the chain zbar = (d/dt + lambda)^2 z with any |zbar| < rho and check
    that |z(t)| stays below omegabar_2 e^{-iota t} + rho_inf/lambda^2 (the per-agent step of
    eq. 42 before the sqrt(N)/sigma_min factor)."""
    text = (ROOT / "specs" / "bench_chain.yaml").read_text() + (
        "simulation:\n  agents:\n    chain: {theta: [0.1, 0.1], x0: [0.5, 0, 0], yhat0: [0.7, -0.4, 0.9]}\n"
        "  cases:\n    c: {chain: '1'}\n")
    design = synth.loads_spec(text, "chain.yaml").at_order(3)
    b = guaranteed_bounds(design)
    lam, iota = design.lam, design.iota
    # z = yhat - sin t (one agent pinned), so z(0) = 0.7, z'(0) = -0.4 - 1 = -1.4.
    w = initial_omega(design)[0]
    assert w[1] == pytest.approx(0.7)                       # omega_2 = z
    assert w[0] == pytest.approx(-1.4 + lam * 0.7)          # omega_1 = z' + lambda z
    assert b.omega_bar[1] == pytest.approx(abs(w[1]) + b.omega_bar[0] / (lam - iota))
    rng = np.random.default_rng(3)
    rho = b.rho
    for _ in range(5):
        f, ph = rng.uniform(0.5, 5), rng.uniform(0, 6)
        zbar = lambda t: 0.999 * rho(t) * np.sign(np.sin(f * t + ph))
        rhs = lambda t, s: [zbar(t) - lam * s[0], s[0] - lam * s[1]]
        sol = solve_ivp(rhs, (0, 8), [w[0], w[1]], max_step=0.01, rtol=1e-9, atol=1e-12)
        bound = b.omega_bar[1] * np.exp(-iota * sol.t) + rho.B / lam ** 2
        assert np.all(np.abs(sol.y[1]) <= bound + 1e-9)
    # omegabar_1 from its own definition, independently of the module's recursion.
    assert b.omega_bar[0] == pytest.approx(abs(w[0]) + (rho.A) / (lam - iota))
    assert rho.A == pytest.approx(2.0 - 0.03)


def test_bounds_command_prints_the_papers_digits(capsys):
    from synth.cli import main
    assert main(["bounds", "--plant", str(PAPER)]) == 0
    out = capsys.readouterr().out
    assert "12.3610 exp(-t) + 0.0721" in out
    assert "12.3617 exp(-t) + 0.0722" in out and "14.7317 exp(-t) + 0.1022" in out


def test_bounds_warns_when_kappa_exceeds_sigma_min(capsys, tmp_path):
    """On this digraph sigma_min(L+B) = 0.0269 < kappa = 0.0342: the distributed bound is not guaranteed."""
    text = PAPER.read_text()
    head, rest = text.split("graph:", 1)
    tail = re.sub(r"yhat0: \[[^]]*\]", "yhat0: [0, 1]", rest[rest.index("simulation:"):])  # z_i(0) = 0
    edges = [("agent2", "agent1"), ("agent3", "agent1"), ("agent4", "agent1"), ("agent3", "agent2"),
             ("agent4", "agent2"), ("agent2", "agent3"), ("agent1", "agent4"), ("agent2", "agent4"),
             ("agent3", "agent4")]
    graph = "graph:\n  edges:\n" + "".join(f"    - {{from: {a}, to: {b}}}\n" for a, b in edges)
    graph += "  leader: {agent1: 1}\n"
    spec = tmp_path / "digraph.yaml"
    spec.write_text(head + graph + tail)
    from synth.cli import main
    assert main(["bounds", "--plant", str(spec)]) == 0
    out = capsys.readouterr().out
    assert "sigma_min(L+B) = 0.02691" in out
    assert "NOT guaranteed" in out
