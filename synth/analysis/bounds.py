"""The guaranteed bounds of Proposition 1 (paper, Appendix B, eq. 42), in closed form.

The filter keeps every |zbar_i(t)| < rho(t) (Theorem 1). Proposition 1 turns that into a
bound on the filter error delta_i = yhat_i - y0:

* zbar_i = (d/dt + lambda)^k omega_k, so omega_{n-1} = z_i and, in general,
  omega_k = (d/dt + lambda)^{n-1-k} z_i: the outputs of a chain of first-order filters.
* |omega_k(t)| <= omegabar_k e^{-iota t} + rho_inf / lambda^k, with
  omegabar_1 = |omega_1(0)| + (rho_0 - rho_inf)/(lambda - iota) and
  omegabar_k = |omega_k(0)| + omegabar_{k-1}/(lambda - iota).
* ||delta|| <= ||z|| / sigma_min(L + B) <= sqrt(N) (omegabar_{n-1} e^{-iota t}
  + rho_inf/lambda^{n-1}) / sigma_min(L + B) = beta_i1(t)                       (eq. 42)
* |e_i| <= |delta_i| + |eps_i| < beta_i1 + beta_i2 = beta_i                      (eq. 22)

The initial values omega_{i,k}(0) come from the initial filter states: with z_i^(m)(0) from
eq. (3), omega_{i,k}(0) = sum_j C(n-1-k, j) lambda^j z_i^(n-1-k-j)(0). The bound must hold for
every agent, so |omega_k(0)| is the maximum over agents (for n = 2 that is max_i |z_i(0)|, as
in the paper). For n = 1 there is no filter chain: |z_i| < rho directly, which the same
formula gives with omegabar_0 = rho_0 - rho_inf.

The fully distributed variant replaces sigma_min(L + B), which needs the whole graph, by
its lower bound kappa = ((N-1)/N)^((N-1)/2) / (N^2 + N - 1) (Remark after Proposition 1).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from math import comb

import numpy as np

from synth.errors import SpecError
from synth.spec.model import Design, initial_z
from synth.spec.paper import is_paper
from synth.spec.probe import leader_at_zero
from synth.words import plural


@dataclass(frozen=True)
class Exponential:
    """A bound A e^{-iota t} + B."""
    A: float
    B: float
    iota: float

    def __call__(self, t):
        return self.A * np.exp(-self.iota * np.asarray(t, dtype=float)) + self.B

    def format(self, digits: int = 4) -> str:
        rate = "" if self.iota == 1 else f"{self.iota:g} "
        return f"{self.A:.{digits}f} exp(-{rate}t) + {self.B:.{digits}f}"


@dataclass(frozen=True)
class Bounds:
    """Proposition 1 for one design.

    ``omega0[k-1]`` is max_i |omega_{i,k}(0)| and ``omega_bar[k-1]`` is omegabar_k, k = 1..n-1.
    ``beta1``/``beta`` use sigma_min(L + B); ``beta1_distributed``/``beta_distributed`` use kappa.
    """
    design_name: str
    N: int
    n: int
    sigma_min: float
    kappa: float
    omega0: tuple[float, ...]
    omega_bar: tuple[float, ...]
    rho: Exponential
    beta2: Exponential
    beta1: Exponential
    beta: Exponential
    beta1_distributed: Exponential
    beta_distributed: Exponential


def graph_matrix(design: Design) -> np.ndarray:
    """L + B: the Laplacian of the in-neighbour weights plus the pinning gains."""
    M = np.zeros((design.N, design.N))
    for a in design.agents:
        for j, w in a.neighbors:
            M[a.index, j] -= w
            M[a.index, a.index] += w
        M[a.index, a.index] += a.b
    return M


def sigma_min(design: Design) -> float:
    """Smallest singular value of L + B (positive under Assumption 1)."""
    return float(np.linalg.svd(graph_matrix(design), compute_uv=False).min())


def kappa(N: int) -> float:
    """Hong's lower bound on sigma_min(L + B), which needs only N."""
    return ((N - 1) / N) ** ((N - 1) / 2) / (N * N + N - 1)


def initial_omega(design: Design) -> np.ndarray:
    """omega_{i,k}(0) for every agent i (rows) and k = 1..n-1 (columns)."""
    if design.simulation is None:
        raise SpecError("the bounds of Proposition 1 depend on the initial filter states; add a "
                        "'simulation:' section with yhat0 for every agent", path=design.source,
                        field="simulation")
    n = design.n
    y0d = leader_at_zero(design.y0, n)
    z = initial_z(design.agents, [s.yhat0 for s in design.simulation.agents], y0d, n)
    lam = design.lam
    out = np.zeros((design.N, max(n - 1, 0)))
    for i, zi in enumerate(z):
        for k in range(1, n):
            p = n - 1 - k          # omega_k = (d/dt + lambda)^p z
            out[i, k - 1] = sum(comb(p, j) * lam ** j * zi[p - j] for j in range(p + 1))
    return out


def guaranteed_bounds(design: Design) -> Bounds:
    """beta_i1(t) and beta_i(t) of Proposition 1 in closed form, with sigma_min and with kappa."""
    n, N, lam, iota = design.n, design.N, design.lam, design.iota
    omega = initial_omega(design)
    omega0 = tuple(float(v) for v in np.abs(omega).max(axis=0)) if n > 1 else ()
    drho = design.rho.p0 - design.rho.pinf
    bars: list[float] = []
    for k in range(1, n):
        prev = drho if k == 1 else bars[-1]
        bars.append(omega0[k - 1] + prev / (lam - iota))
    top = bars[-1] if bars else drho          # omegabar_{n-1}; for n = 1, |z| < rho itself
    rinf = design.rho.pinf / lam ** (n - 1)
    b2 = Exponential(design.beta2.p0 - design.beta2.pinf, design.beta2.pinf, iota)

    def pair(s: float) -> tuple[Exponential, Exponential]:
        b1 = Exponential(math.sqrt(N) * top / s, math.sqrt(N) * rinf / s, iota)
        return b1, Exponential(b1.A + b2.A, b1.B + b2.B, iota)

    s = sigma_min(design)
    kap = kappa(N)
    beta1, beta = pair(s)
    beta1_d, beta_d = pair(kap)
    return Bounds(design_name=design.name, N=N, n=n, sigma_min=s, kappa=kap, omega0=omega0,
                  omega_bar=tuple(bars), rho=Exponential(drho, design.rho.pinf, iota), beta2=b2,
                  beta1=beta1, beta=beta, beta1_distributed=beta1_d, beta_distributed=beta_d)


def _rescaled(beta1: Exponential, sigma: float, plus: Exponential | None = None) -> Exponential:
    """beta_i1 (plus beta_i2) recomputed with sigma_min rounded to four significant digits.

    The paper's Section IV prints beta_i1 = 12.3617 e^-t + 0.0722: those digits follow from
    sigma_min = 0.4158, the four-digit rounding of 0.41582.
    """
    f = sigma / float(f"{sigma:.4g}")
    A, B = beta1.A * f, beta1.B * f
    if plus is not None:
        A, B = A + plus.A, B + plus.B
    return Exponential(A, B, beta1.iota)


def format_bounds(b: Bounds) -> str:
    """A human-readable account of Proposition 1 for ``synth bounds``."""
    lines = [f"Proposition 1 for {b.design_name}: N = {plural(b.N, 'agent')}, order n = {b.n}",
             f"  rho(t)      = {b.rho.format()}",
             f"  beta_i2(t)  = {b.beta2.format()}"]
    for k, (w0, wb) in enumerate(zip(b.omega0, b.omega_bar), start=1):
        lines.append(f"  omega_{k}: max_i |omega_i{k}(0)| = {w0:.4f}, omegabar_{k} = {wb:.4f}")
    lines += ["",
              f"With sigma_min(L+B) = {b.sigma_min:.5f} (needs the whole graph):",
              f"  beta_i1(t) = {b.beta1.format()}",
              f"  beta_i(t)  = {b.beta.format()}",
              f"With sigma_min rounded to four digits, {float(f'{b.sigma_min:.4g}'):g}"
              + (" (the paper's Section IV rounds it so):" if is_paper(b.design_name) else ":"),
              f"  beta_i1(t) = {_rescaled(b.beta1, b.sigma_min).format()}",
              f"  beta_i(t)  = {_rescaled(b.beta1, b.sigma_min, b.beta2).format()}",
              "",
              f"Fully distributed, kappa = ((N-1)/N)^((N-1)/2)/(N^2+N-1) = {b.kappa:.5f}:",
              f"  beta_i1(t) = {b.beta1_distributed.format()}",
              f"  beta_i(t)  = {b.beta_distributed.format()}"]
    # Hong and Pan's kappa bounds sigma_min for undirected graphs; on some digraphs it does not.
    if b.kappa > b.sigma_min:
        lines.append(f"  warning: kappa > sigma_min(L+B) = {b.sigma_min:.5f} for this directed graph, so "
                     "these distributed bounds are NOT guaranteed here")
    else:
        lines.append("  (kappa <= sigma_min(L+B) holds for this graph, so these bounds hold too)")
    return "\n".join(lines) + "\n"
