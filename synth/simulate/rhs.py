"""The closed loop's right-hand sides (all CasADi, or the law from a backend such as the
generated C) and its exact Jacobian, in the shapes scipy's implicit solvers call.

scipy calls the right-hand side some 10 000 times a case, so nothing is converted per call:
the CasADi Functions are evaluated in place through CasADi's buffer interface on numpy
arrays made once (a plain call from Python costs about 70 us, the buffered one about 2 us),
and the generated C through :class:`~synth.simulate.adapters.c_runtime.NetworkCall`, whose
ctypes pointers are made once.
"""

from __future__ import annotations

from collections.abc import Sequence

import casadi as ca
import numpy as np

from synth.law.backstepping import DerivedLaw
from synth.simulate.adapters.casadi_law import LawBackend
from synth.simulate.closed_loop import ClosedLoop
from synth.status import OK


class Buffered:
    """A CasADi Function evaluated in place: ``args`` and ``res`` are float64 arrays made once
    (the nonzeros of each input and output); fill ``args``, call, read ``res``."""

    def __init__(self, f: ca.Function, args: Sequence[np.ndarray | None] = ()) -> None:
        given = list(args) + [None] * (f.n_in() - len(args))
        self.args = [np.zeros(f.nnz_in(i)) if a is None else a for i, a in enumerate(given)]
        self.res = [np.zeros(f.nnz_out(i)) for i in range(f.n_out())]
        for i, a in enumerate(self.args):
            if a.dtype != np.float64 or a.size != f.nnz_in(i) or not a.flags.c_contiguous:
                raise ValueError(f"{f.name()}: input {i} needs {f.nnz_in(i)} contiguous float64 entries")
        self._buf, self._eval = f.buffer()
        for i, a in enumerate(self.args):
            self._buf.set_arg(i, a.data)
        for i, r in enumerate(self.res):
            self._buf.set_res(i, r.data)

    def __call__(self) -> None:
        self._eval()


class CasadiRhs:
    """The whole closed loop as one CasADi Function call."""

    def __init__(self, cl: ClosedLoop) -> None:
        self.f = Buffered(cl.rhs)
        self._t, self._s = self.f.args
        self._out = self.f.res[0]

    def __call__(self, t: float, s: np.ndarray) -> np.ndarray:
        self._t[0] = t
        self._s[:] = s
        self.f()
        return self._out.copy()       # scipy keeps the arrays it is handed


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
        self.sw = [L.w(i) for i in range(L.N)]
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
        return self.network(t, s[ix["x"]], s[ix["yhat"]], th, s[ix["chi"]], *((s[ix["w"]],) if "w" in ix else ()))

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
            c = self.backend.control(i, t, s[sx], yh, s[sth], s[sc], nu, *((s[self.sw[i]],) if self.law.agents[i].nw
                                                                            else ()))
            if c.status != OK:
                self.status = (i, c.status)
                return np.full_like(s, np.nan)
            u[i] = c.u
            out[sy.start:sy.stop - 1] = yh[1:]
            out[sy.stop - 1] = nu
            out[sth] = c.theta_hat_dot
            out[sc] = c.chi_dot
            out[self.sw[i]] = c.w_dot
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
        if "w" in ix:
            out[ix["w"]] = r.w_dot
        return out


def assembly(cl: ClosedLoop, net) -> ca.Function:
    """The whole derivative from the state and the C's raw output structs: ``(t, s, filter
    structs, control structs) -> s'`` (the plants under the C's u, the filters' chains and nu,
    theta_hat' and chi'); for a lifted loop (``cl.params``) the plants' numbers p are its last input."""
    L = cl.layout
    f_flat, c_flat = net.flat("filt"), net.flat("ctrl")
    has_chi = "chi" in (net.state.dtype.names or ())
    t = ca.SX.sym("t")
    s = ca.SX.sym("s", L.size)
    F = ca.SX.sym("F", f_flat.size)
    C = ca.SX.sym("C", c_flat.size)
    P = [ca.SX.sym("p", cl.params.size)] if cl.params is not None else []
    u = ca.vertcat(*[C[net.field_index("ctrl", "u", i)] for i in range(L.N)])
    plant = cl.plant(t, s, u, *P)
    rows = [plant[k] for k in range(L.size)]
    for i in range(L.N):
        yh = L.yhat(i)
        for k in range(L.n - 1):
            rows[yh.start + k] = s[yh.start + k + 1]
        rows[yh.stop - 1] = F[net.field_index("filt", "nu", i)]
        for k in range(L.d[i]):
            rows[L.theta_hat(i).start + k] = C[net.field_index("ctrl", "theta_hat_dot", i, k)]
        rows[L.chi(i)] = C[net.field_index("ctrl", "chi_dot", i)] if has_chi else ca.SX(0)
        for k in range(L.w(i).stop - L.w(i).start):
            rows[L.w(i).start + k] = C[net.field_index("ctrl", "w_dot", i, k)]
    return ca.Function("cl_assemble", [t, s, F, C, *P], [ca.vertcat(*rows)])


class NetworkRhs:
    """The law from the generated C in one ``<name>_network_eval`` call, the plants from CasADi,
    with nothing converted or allocated per call but the returned derivative.

    Per call: the state is gathered into the C's ``x`` and ``state`` arrays with two
    precomputed index arrays; the C evaluates every agent; one buffered CasADi Function
    (``assemble``) reads the state and the C's raw output structs and returns the whole
    derivative (the plants under u, the filters' chains and nu, theta_hat' and chi').
    A non-OK status makes the derivative NaN, as in :class:`BackendRhs`.
    """

    def __init__(self, cl: ClosedLoop, law: DerivedLaw, net) -> None:
        self.cl, self.law, self.net = cl, law, net
        L = cl.layout
        self.status: tuple[int, int] | None = None    # (agent, status) of the last failed call (sticky)
        # Gather: where each entry of the C's flat x and state comes from in s (pads: none).
        x_flat, st_flat = net.flat("x"), net.flat("state")
        self._x_src = np.concatenate([np.arange(L.x(i).start, L.x(i).stop) for i in range(L.N)])
        st_src = np.full(st_flat.size, -1, dtype=np.intp)
        has_chi = "chi" in (net.state.dtype.names or ())
        for i in range(L.N):
            for k in range(L.n):
                st_src[net.field_index("state", "yhat", i, k)] = L.yhat(i).start + k
            for k in range(L.d[i]):
                st_src[net.field_index("state", "theta_hat", i, k)] = L.theta_hat(i).start + k
            if has_chi:                              # a law without a Nussbaum gain has no chi in C
                st_src[net.field_index("state", "chi", i)] = L.chi(i)
            for k in range(L.w(i).stop - L.w(i).start):     # the family's own states, where it has them
                st_src[net.field_index("state", "w", i, k)] = L.w(i).start + k
        self._pads = np.flatnonzero(st_src < 0)       # unused theta_hat slots (d_i < d_max), kept 0
        self._st_src = np.where(st_src < 0, 0, st_src)
        self._x_flat, self._st_flat = x_flat, st_flat
        self._same = net.real == np.float64
        if not self._same:                           # a float package: gather in double, then round
            self._x64, self._st64 = np.zeros(x_flat.size), np.zeros(st_flat.size)
        # Scatter: one CasADi Function from (t, s, filter structs, control structs) to s'.
        f_flat, c_flat = net.flat("filt"), net.flat("ctrl")
        self._f_flat, self._c_flat = f_flat, c_flat
        if cl.params is not None:
            raise ValueError("NetworkRhs evaluates a closed loop with its numbers in it, not a lifted one")
        assemble = assembly(cl, net)
        self.assemble = assemble      # the compiled loop (synth.simulate.cvode_c) generates it as C
        if self._same:
            self._asm = Buffered(assemble, [None, None, f_flat, c_flat])
        else:
            self._asm = Buffered(assemble)
        self._t, self._s = self._asm.args[0], self._asm.args[1]
        self._out = self._asm.res[0]

    def eval_law(self, t: float, s: np.ndarray) -> int:
        """Evaluate the C at (t, s) into ``net``'s arrays; the first non-OK status or OK."""
        if self._same:
            np.take(s, self._x_src, out=self._x_flat)
            np.take(s, self._st_src, out=self._st_flat)
        else:
            np.take(s, self._x_src, out=self._x64)
            np.take(s, self._st_src, out=self._st64)
            self._x_flat[:] = self._x64
            self._st_flat[:] = self._st64
        if self._pads.size:
            self._st_flat[self._pads] = 0.0
        return self.net(t)

    def __call__(self, t: float, s: np.ndarray) -> np.ndarray:
        first = self.eval_law(t, s)
        if first != OK:
            self.status = (int(np.flatnonzero(self.net.status != OK)[0]), first)
            return np.full_like(s, np.nan)
        if not self._same:
            self._asm.args[2][:] = self._f_flat
            self._asm.args[3][:] = self._c_flat
        self._t[0] = t
        self._s[:] = s
        self._asm()
        return self._out.copy()       # scipy keeps the arrays it is handed


def make_rhs(cl: ClosedLoop, law: DerivedLaw, backend: LawBackend | None):
    """The right-hand side for a backend: all CasADi (None), the C's network call set up once
    (a backend with ``network_call``), else :class:`BackendRhs`."""
    if backend is None:
        return CasadiRhs(cl)
    make = getattr(backend, "network_call", None)
    if make is not None:
        return NetworkRhs(cl, law, make())
    return BackendRhs(cl, law, backend)


class Jacobian:
    """The closed loop's exact Jacobian, buffered; dense, or sparse (CSC) for large loops."""

    def __init__(self, cl: ClosedLoop, sparse: bool) -> None:
        self.f = Buffered(cl.jac)
        self._t, self._s = self.f.args
        self._nz = self.f.res[0]
        self.sparse = sparse
        sp = cl.jac.sparsity_out(0)
        self.shape = (sp.size1(), sp.size2())
        self.indptr = np.asarray(sp.colind())
        self.indices = np.asarray(sp.row())
        cols = np.repeat(np.arange(self.shape[1]), np.diff(self.indptr))
        self._flat = self.indices * self.shape[1] + cols      # the nonzeros' places, row-major

    def __call__(self, t: float, s: np.ndarray):
        self._t[0] = t
        self._s[:] = s
        self.f()
        nz = self._nz
        if not np.all(np.isfinite(nz)):
            # scipy would die in its LU ("array must not contain infs or NaNs").
            raise NonFinite(float(t), np.array(s, dtype=float), "the Jacobian")
        if self.sparse:
            import scipy.sparse as sps  # here: a run by CVODE does not pay its import (0.15 s)

            return sps.csc_matrix((nz.copy(), self.indices, self.indptr), shape=self.shape)
        J = np.zeros(self.shape)
        J.flat[self._flat] = nz
        return J


class NonFinite(Exception):
    """The closed loop's Jacobian (or right-hand side) is not finite at (t, s)."""

    def __init__(self, t: float, s: np.ndarray, what: str) -> None:
        super().__init__(what)
        self.t, self.s, self.what = t, s, what
