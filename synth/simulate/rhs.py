"""The closed loop's right-hand sides (all CasADi, or the law from a backend such as the
generated C) and its exact Jacobian, in the shapes scipy's implicit solvers call."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sps

from synth.law.backstepping import DerivedLaw
from synth.simulate.adapters.casadi_law import LawBackend
from synth.simulate.closed_loop import ClosedLoop
from synth.status import OK


class CasadiRhs:
    """The whole closed loop as one CasADi Function call."""

    def __init__(self, cl: ClosedLoop) -> None:
        self.f = cl.rhs

    def __call__(self, t: float, s: np.ndarray) -> np.ndarray:
        return np.asarray(self.f(t, s)).ravel()


class BackendRhs:
    """The law from a backend (the generated C), the plants from CasADi.

    With a backend that offers ``network`` (the C: ``<name>_network_eval``) the whole law
    is one call; otherwise it is called agent by agent. A non-OK status (a funnel left,
    NaN or overflow; the C then returns u = 0) must not be integrated as if it were a
    value, so the right-hand side turns into NaN and the solver rejects the step.
    """

    def __init__(self, cl: ClosedLoop, law: DerivedLaw, backend: LawBackend) -> None:
        self.cl, self.law, self.backend = cl, law, backend
        L = cl.layout
        self.sl = [(L.x(i), L.yhat(i), L.theta_hat(i), L.chi(i)) for i in range(L.N)]
        self.nbr = [np.concatenate([np.arange(L.yhat(j).start, L.yhat(j).stop) for j in a.neighbors])
                    if a.neighbors else np.zeros(0, dtype=int) for a in law.agents]
        self.ix = L.index_arrays()
        self.th_mask = self.ix["theta_hat"] >= 0
        self.plant = cl.plant
        self.network = getattr(backend, "network", None)
        self.status: tuple[int, int] | None = None    # (agent, status) of the last failed call (sticky)

    def law_network(self, t: float, s: np.ndarray):
        assert self.network is not None         # only called for a backend that has one
        ix = self.ix
        th = np.where(self.th_mask, s[ix["theta_hat"]], 0.0)
        return self.network(t, s[ix["x"]], s[ix["yhat"]], th, s[ix["chi"]])

    def __call__(self, t: float, s: np.ndarray) -> np.ndarray:
        if self.network is not None:
            return self._network_rhs(t, s)
        u = np.zeros(len(self.sl))
        out = np.empty_like(s)
        for i, (sx, sy, sth, sc) in enumerate(self.sl):
            yh = s[sy]
            nu, _zbar, _zf, st = self.backend.filter(i, t, yh, s[self.nbr[i]])
            if st != OK:
                self.status = (i, st)
                return np.full_like(s, np.nan)
            c = self.backend.control(i, t, s[sx], yh, s[sth], s[sc], nu)
            if c.status != OK:
                self.status = (i, c.status)
                return np.full_like(s, np.nan)
            u[i] = c.u
            out[sy.start:sy.stop - 1] = yh[1:]
            out[sy.stop - 1] = nu
            out[sth] = c.theta_hat_dot
            out[sc] = c.chi_dot
        px = np.asarray(self.plant(t, s, u)).ravel()
        for sx, *_ in self.sl:
            out[sx] = px[sx]
        return out

    def _network_rhs(self, t: float, s: np.ndarray) -> np.ndarray:
        first, r = self.law_network(t, s)
        if first != OK:
            self.status = (int(np.flatnonzero(r.status != OK)[0]), int(first))
            return np.full_like(s, np.nan)
        ix = self.ix
        out = np.asarray(self.plant(t, s, r.u)).ravel()      # fills the x rows, zeros elsewhere
        yi = ix["yhat"]
        out[yi[:, :-1]] = s[yi[:, 1:]]
        out[yi[:, -1]] = r.nu
        out[ix["theta_hat"][self.th_mask]] = r.theta_hat_dot[self.th_mask]
        out[ix["chi"]] = r.chi_dot
        return out


class Jacobian:
    def __init__(self, cl: ClosedLoop, sparse: bool) -> None:
        self.f = cl.jac
        self.sparse = sparse
        sp = cl.jac.sparsity_out(0)
        self.shape = (sp.size1(), sp.size2())
        self.indptr = np.asarray(sp.colind())
        self.indices = np.asarray(sp.row())

    def __call__(self, t: float, s: np.ndarray):
        J = self.f(t, s)
        nz = np.asarray(J.nonzeros())
        if not np.all(np.isfinite(nz)):
            # scipy would die in its LU ("array must not contain infs or NaNs").
            raise NonFinite(float(t), np.array(s, dtype=float), "the Jacobian")
        if self.sparse:
            return sps.csc_matrix((nz, self.indices, self.indptr), shape=self.shape)
        return np.asarray(J)


class NonFinite(Exception):
    """The closed loop's Jacobian (or right-hand side) is not finite at (t, s)."""

    def __init__(self, t: float, s: np.ndarray, what: str) -> None:
        super().__init__(what)
        self.t, self.s, self.what = t, s, what
