"""The float build's error against double, on the paper's law (issue 3, section 3).

At 10^4 seeded random points inside the funnels (|zeta_track| <= 0.9 for control,
|zeta_filter| <= 0.9 for the filter), 2500 per agent of specs/paper.yaml, the
``--precision float`` package (through its generated wrapper) is compared with the CasADi
law in double evaluated at the same inputs rounded to float32, so that the figures are the
arithmetic error of the float code, not the rounding of its inputs.

Two figures per output (u, nu, theta_hat_dot, chi_dot):
* the relative error |f - d| / |d|; its maximum comes from points where the output is
  nearly zero while the terms it is the sum of are O(1) (cancellation);
* the scaled error |f - d| / max(|d|, 1), which is relative for |d| >= 1 and absolute
  below.
The bounds below are twice the measured median and 99th percentile of the relative error and
twice the measured maximum of the scaled error (tests/test_float_precision.py run as a script
prints the measurement; docs/benchmarks.md quotes it).

    .venv/bin/python tests/test_float_precision.py
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from c_harness import cc, make_package

# Every test here shares one expensive module fixture.
pytestmark = pytest.mark.slow

POINTS_PER_AGENT = 2500
ZETA_MAX = 0.9
SEED = 20240611
OUTPUTS = ("u", "nu", "theta_hat_dot", "chi_dot")

# Measured on x86-64 glibc (gcc 12, -O2) with SEED, then doubled: (median, p99) of the relative
# error and the max of the scaled error. The max of the relative error is the one point nearest
# a zero crossing of the output; it moves with any change of the printed kernel (3e-4 to 7e-4
# seen), so it is only held to a loose sanity bound.
BOUND_REL = {"u": (3.5e-7, 1e-5), "nu": (2e-7, 1.1e-5), "theta_hat_dot": (3e-7, 7e-6),
             "chi_dot": (3.5e-7, 1e-5)}
BOUND_REL_MAX = 5e-3
BOUND_SCALED_MAX = {"u": 1e-4, "nu": 1.3e-4, "theta_hat_dot": 1.4e-5, "chi_dot": 2.4e-5}


def _f32(a):
    return np.asarray(a, dtype=np.float32).astype(np.float64)


def measure(tmp: Path, points_per_agent: int = POINTS_PER_AGENT, seed: int = SEED) -> dict:
    """{output: (got_float, want_double) arrays} over the sampled points."""
    from synth.emit.backends.python.loader import load_wrapper

    pkg = make_package(tmp, "paper", None, "float")
    m = load_wrapper(str(pkg.dir))
    design, law = pkg.design, pkg.law
    rng = np.random.default_rng(seed)
    b_p0, b_inf = design.beta2.p0, design.beta2.pinf
    iota = design.iota
    pairs: dict[str, list] = {k: [] for k in OUTPUTS}
    for a in law.agents:
        fa = m.AGENTS[a.index]
        # control at points inside the tracking funnel
        count = 0
        while count < points_per_agent:
            t = float(_f32(rng.uniform(0.0, 5.0)))
            beta = (b_p0 - b_inf) * np.exp(-iota * t) + b_inf
            yhat = _f32(rng.normal(0.0, 1.0, a.n))
            x = rng.normal(0.0, 1.0, a.n)
            x[0] = yhat[0] + rng.uniform(-ZETA_MAX, ZETA_MAX) * beta
            x = _f32(x)
            th = _f32(rng.normal(0.0, 1.0, a.d))
            chi = float(_f32(rng.normal()))
            nu = float(_f32(rng.normal()))
            ref = [np.array(v, dtype=float).ravel() for v in a.control(t, x, yhat, th, chi, nu)]
            if not abs(ref[6][0]) <= ZETA_MAX:
                continue
            status, r = fa.control_status(t, x, yhat, th, chi, nu)
            assert status == 0, f"float control of {a.name} failed with status {status} at t={t}"
            pairs["u"].append((r.u, ref[0][0]))
            pairs["chi_dot"].append((r.chi_dot, ref[2][0]))
            pairs["theta_hat_dot"] += list(zip(np.asarray(r.theta_hat_dot, float)[:a.d], ref[3]))
            count += 1
        # filter at points inside the filter funnel: neighbours near the own states, and
        # pinned agents near the leader (y0 = sin t in the paper's spec)
        count = 0
        while count < points_per_agent:
            t = float(_f32(rng.uniform(0.0, 5.0)))
            if a.b:
                centre = np.array([np.sin(t), np.cos(t)])[: a.n]
            else:
                centre = rng.normal(0.0, 1.0, a.n)
            yhat = _f32(centre + rng.normal(0.0, 0.3, a.n))
            y_nbr = _f32(np.tile(yhat, len(a.neighbors)) + rng.normal(0.0, 0.3, a.n * len(a.neighbors)))
            ref = [float(v) for v in a.filter(t, yhat, y_nbr)]
            if not abs(ref[2]) <= ZETA_MAX:
                continue
            status, r = fa.filter_status(t, yhat, y_nbr)
            assert status == 0, f"float filter of {a.name} failed with status {status} at t={t}"
            pairs["nu"].append((r.nu, ref[0]))
            count += 1
    return {k: np.array(v, dtype=float) for k, v in pairs.items()}


def statistics(pairs: dict) -> dict:
    """{output: {"rel": (median, p99, max), "scaled": (median, p99, max), "n": count}}."""
    out = {}
    for k, v in pairs.items():
        got, want = v[:, 0], v[:, 1]
        err = np.abs(got - want)
        rel = err / np.abs(want)
        scaled = err / np.maximum(np.abs(want), 1.0)
        out[k] = {"n": len(v),
                  "rel": (np.median(rel), np.quantile(rel, 0.99), rel.max()),
                  "scaled": (np.median(scaled), np.quantile(scaled, 0.99), scaled.max()),
                  "worst_ref": float(want[rel.argmax()])}
    return out


@pytest.fixture(scope="module")
def stats(tmp_path_factory):
    if cc() is None:
        pytest.skip("no C compiler (cc/gcc) on PATH")
    return statistics(measure(tmp_path_factory.mktemp("float")))


@pytest.mark.parametrize("output", OUTPUTS)
def test_float_error_within_the_measured_bound(stats, output):
    s = stats[output]
    assert s["n"] >= POINTS_PER_AGENT
    med, p99, mx = s["rel"]
    assert med <= BOUND_REL[output][0] and p99 <= BOUND_REL[output][1], (output, s)
    assert mx <= BOUND_REL_MAX, (output, s)
    assert s["scaled"][2] <= BOUND_SCALED_MAX[output], (output, s)


def test_float_is_really_float(stats):
    """A float build that silently computed in double would show errors near 1e-16."""
    assert stats["u"]["rel"][0] > 1e-9


def _markdown(s: dict) -> str:
    rows = ["| output | points | rel. median | rel. p99 | rel. max (at d =) | scaled median | scaled max |",
            "|---|---:|---:|---:|---:|---:|---:|"]
    for k, v in s.items():
        rows.append(f"| {k} | {v['n']} | {v['rel'][0]:.1e} | {v['rel'][1]:.1e} | "
                    f"{v['rel'][2]:.1e} ({v['worst_ref']:.2g}) | {v['scaled'][0]:.1e} | "
                    f"{v['scaled'][2]:.1e} |")
    return "\n".join(rows)


if __name__ == "__main__":
    import tempfile
    with tempfile.TemporaryDirectory() as d:
        print(_markdown(statistics(measure(Path(d)))))
