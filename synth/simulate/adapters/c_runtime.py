"""The generated C as the simulator's law backend: the code that ships is the code simulated.

:class:`CBackend` renders the design exactly as ``synth --plant P`` would
(:func:`synth.emit.render`: the same bytes), writes it once into a cache folder keyed by
the hash of those bytes, and loads the generated Python wrapper from there; the wrapper
builds the shared library with the generated Makefile on first use. Every value the
simulator takes from this backend goes through the wrapper's functions:

* ``filter``/``control``/``step``: the per-agent entry points (``AGENTS[i].*_status``);
* ``network``: ``<name>_network_eval``, every agent in one call;
* ``network_call``: the same C function with its arguments set up once
  (:class:`NetworkCall`), which the continuous loop's right-hand side calls: the wrapper's
  ``network_eval_status`` converts and allocates its arguments on every call, which cost
  more than the C itself.

The package comes from :mod:`synth.cache`.
"""

from __future__ import annotations

import ctypes
from pathlib import Path

import numpy as np

from synth.emit.backends.python.loader import load_wrapper
from synth.emit.cache import cached_folder
from synth.errors import GenerationError
from synth.law.backstepping import DerivedLaw, reference_function
from synth.simulate.adapters.casadi_law import ControlOut
from synth.status import OK
from synth.words import plural


class CBackend:
    """The law through the generated C wrapper (double precision unless told otherwise)."""
    name = "c"

    def __init__(self, law: DerivedLaw, package: str | Path | None = None,
                 precision: str = "double") -> None:
        self.law = law
        self.folder = Path(package) if package is not None else cached_folder(law, precision)
        self.mod = load_wrapper(self.folder)
        m = self.mod
        if m.N != law.n or m.N_AGENTS != len(law.agents):
            raise GenerationError(f"{self.folder} holds a package for n = {m.N} and {plural(m.N_AGENTS, 'agent')}, "
                                  f"not n = {law.n} and {len(law.agents)}; regenerate it")
        for a, w in zip(law.agents, m.AGENTS):
            if tuple(w.neighbors) != tuple(a.neighbors) or w.d != a.d:
                raise GenerationError(f"{self.folder}: agent {a.name} has other neighbours or d; regenerate it")
        m.library()                                 # build now, not inside the first step
        self._agents = m.AGENTS
        self._state = np.zeros(m.N_AGENTS, dtype=m.STATE_DTYPE)
        self._has_chi = "chi" in (m.STATE_DTYPE.names or ())
        self._has_w = "w" in (m.STATE_DTYPE.names or ())     # the family's own states
        self._has_u_command = "u_command" in (m.CONTROL_DTYPE.names or ())    # an agent has an actuator limit
        self._network = getattr(m, f"{law.design.name}_network_eval_status")
        # `leader: input`: the simulator feeds the spec's simulation.reference in, as firmware would.
        self._ref = None
        if law.design.leader_input:
            # CasADi's buffer interface: a plain Function call from Python costs ~0.2 ms, which
            # more than doubled the right-hand side; the buffer evaluates in place.
            self._ref_t, self._ref_y0 = np.zeros(1), np.zeros(law.n + 1)
            self._ref_buf, self._ref = reference_function(law.design).buffer()
            self._ref_buf.set_arg(0, self._ref_t.data)
            self._ref_buf.set_res(0, self._ref_y0.data)

    def _y0(self, i: int | None, t: float):
        """The reference at t for agent i (None: the network call), or None when it takes none."""
        if self._ref is None or (i is not None and not self.law.agents[i].y0_input):
            return None
        self._ref_t[0] = t
        self._ref()
        return self._ref_y0.copy()

    def reference(self, t: float) -> np.ndarray | None:
        """The y0 vector (y0, y0', ..., y0^(n)) this backend feeds the pinned agents at t.

        Parameters
        ----------
        t : float
            The time.

        Returns
        -------
        numpy.ndarray or None
            ``n + 1`` values from ``simulation.reference`` (double), or None for an
            expression leader.
        """
        return self._y0(None, t)

    # -- the per-agent protocol (synth.backends.casadi_law.LawBackend)
    def filter(self, i, t, yhat, y_nbr):
        st, f = self._agents[i].filter_status(t, yhat, y_nbr, self._y0(i, t))
        return f.nu, f.zbar, f.zeta_filter, st

    def control(self, i, t, x, yhat, theta_hat, chi, nu, w=None):
        extra = {"w": w} if self._has_w else {}
        st, c = self._agents[i].control_status(t, x, yhat, theta_hat, chi, float(nu), **extra)
        return ControlOut(c.u, c.ubar, c.chi_dot, c.theta_hat_dot, c.e, c.alpha, c.zeta_track, st,
                          np.asarray(c.w_dot) if self._has_w else np.zeros(0), getattr(c, "u_command", c.u))

    def step(self, i, t, dt, x, y_nbr, yhat, theta_hat, chi, w=None):
        """One controller sample (RK4 in C, x and y_nbr held): (status, StepResult)."""
        extra = {"w": w} if self._has_w else {}
        return self._agents[i].step_status(t, dt, x, y_nbr, yhat, theta_hat, chi, self._y0(i, t), **extra)

    # -- one sample of every agent's generated step, with preallocated ctypes arguments
    def _prepare_steps(self) -> None:
        import ctypes
        m, lib = self.mod, self.mod.library()
        N, n = m.N_AGENTS, m.N
        # The buffers are handed to C as real*: a float package needs float32 ones (float64
        # buffers there were read as pairs of floats: garbage x and y_nbr).
        rdt = np.float32 if ctypes.sizeof(m.real) == 4 else np.float64
        self._sx = np.zeros((N, n), dtype=rdt)
        self._sst = np.zeros(N, dtype=m.STATE_DTYPE)
        self._sout = np.zeros(N, dtype=m.CONTROL_DTYPE)
        self._snb = [np.zeros(len(a.neighbors) * n, dtype=rdt) for a in self._agents]
        self._snb_rows = [np.asarray(a.neighbors, dtype=int) for a in self._agents]
        p_real = ctypes.POINTER(m.real)
        self._sargs = []
        self._sy0 = np.zeros(n + 1, dtype=rdt)     # real* too (a float64 one read as garbage y0)
        y0p = self._sy0.ctypes.data_as(p_real)
        for i, a in enumerate(self._agents):
            self._sargs.append((
                getattr(lib, a.c_name + "_step"),
                (y0p,) if self.law.agents[i].y0_input else (),
                self._sx[i].ctypes.data_as(p_real),
                self._snb[i].ctypes.data_as(p_real) if self._snb[i].size else None,
                ctypes.cast(self._sst.ctypes.data + i * m.STATE_DTYPE.itemsize, ctypes.POINTER(m.State)),
                ctypes.cast(self._sout.ctypes.data + i * m.CONTROL_DTYPE.itemsize, ctypes.POINTER(m.ControlOut))))

    def step_network(self, t: float, dt: float, x, yhat, theta_hat, chi, w=None):
        """Every agent's ``<name>_<agent>_step(t, dt, ...)`` on the network's states at t
        (synchronous: all neighbour states are read before any agent advances).
        Returns (status[N], u[N], yhat, theta_hat (N x d_max), chi, zeta_filter, zeta_track), and
        the advanced w (N x NW) last when ``w`` (the family's own states) is given."""
        if not hasattr(self, "_sargs"):
            self._prepare_steps()
        self._sx[:] = x
        st = self._sst
        st["yhat"] = yhat
        st["theta_hat"] = theta_hat
        if self._has_chi:               # a law without a Nussbaum gain has no chi in its C state
            st["chi"] = chi
        if w is not None:
            st["w"] = w
        for buf, rows in zip(self._snb, self._snb_rows):
            if buf.size:
                buf[:] = yhat[rows].ravel()
        y0 = self._y0(None, t)
        if y0 is not None:
            self._sy0[:] = y0
        status = np.array([fn(t, dt, *ref, xp, nb, sp, op) for fn, ref, xp, nb, sp, op in self._sargs])
        out = self._sout
        res = (status, out["u"].copy(), st["yhat"].copy(), st["theta_hat"].copy(),
               st["chi"].copy() if self._has_chi else np.array(chi, dtype=float).copy(),
               out["zeta_filter"].copy(), out["zeta_track"].copy())
        return res + (st["w"].copy(),) if w is not None else res

    def step_agent(self, i: int, t: float, dt: float, x, y_nbr, yhat, theta_hat, chi, y0=None, w=None):
        """One agent's ``step()`` through the buffers prepared once (a networked run steps the
        agents one at a time, each on its own clock and with its own neighbour values).
        Returns (status, u, yhat, theta_hat (d_i), chi, zeta_filter, zeta_track), the advanced
        w when ``w`` (the family's own states) is given, and last the law's command u_command
        (u before the actuator limit; u itself for a package without limits)."""
        if not hasattr(self, "_sargs"):
            self._prepare_steps()
            # The state and control structs hold reals only: flat views of them make a step's
            # arguments a few slice copies instead of structured-field accesses.
            self._sq = self._sst.view(self._sx.dtype).reshape(len(self._sst), -1)
            self._so = self._sout.view(self._sx.dtype).reshape(len(self._sout), -1)
        fn, ref, xp, nb, sp, op = self._sargs[i]
        n, d, dmax = self.mod.N, self.law.agents[i].d, self.mod.D_MAX
        q = self._sq[i]
        self._sx[i] = x
        q[:n] = yhat
        q[n:n + d] = theta_hat
        if self._has_chi:
            q[n + dmax] = chi
        if w is not None:
            self._sst[i]["w"] = w
        if self._snb[i].size:
            self._snb[i][:] = y_nbr
        if ref:
            self._sy0[:] = y0
        status = fn(t, dt, *ref, xp, nb, sp, op)
        o = self._so[i]
        # zeta_filter and zeta_track close the control struct, unless the law's w_dot follows them
        # (or u_command, which an actuator limit adds last)
        zf, zt = ((float(o[-2]), float(o[-1])) if not (self._has_w or self._has_u_command)
                  else (float(self._sout[i]["zeta_filter"]), float(self._sout[i]["zeta_track"])))
        res: tuple = (status, float(o[0]), q[:n].copy(), q[n:n + d].copy(),
                      float(q[n + dmax]) if self._has_chi else chi, zf, zt)
        if w is not None:
            res = res + (self._sst[i]["w"].copy(),)
        return res + (float(self._sout[i]["u_command"]) if self._has_u_command else float(o[0]),)

    def last_zbar(self, i: int) -> float:
        """zbar_i of agent i's last :meth:`step_agent` (its control result's copy of the filter's)."""
        return float(self._sout[i]["zbar"])

    # -- the whole network in one call
    def network(self, t: float, x: np.ndarray, yhat: np.ndarray, theta_hat: np.ndarray, chi: np.ndarray,
                w: np.ndarray | None = None):
        """``<name>_network_eval``: x and yhat (N x n), theta_hat (N x d_max), chi (N), and the
        family's own states w (N x NW) where it has them. Returns (first non-OK status or OK, NetworkResult)."""
        st = self._state
        st["yhat"] = yhat
        st["theta_hat"] = theta_hat
        if self._has_chi:
            st["chi"] = chi
        if self._has_w and w is not None:
            st["w"] = w
        return self._network(t, x, st, self._y0(None, t))

    def network_call(self) -> NetworkCall:
        """``<name>_network_eval`` with its arguments allocated and pointed to once."""
        return NetworkCall(self)


class NetworkCall:
    """``<name>_network_eval`` on arrays made once, the ctypes pointers to them made once.

    Fill ``x`` (N n reals, agent-major) and ``state`` (``STATE_DTYPE``), call with t, then
    read ``filt`` (``FILTER_DTYPE``), ``ctrl`` (``CONTROL_DTYPE``) and ``status``. The arrays
    are in the package's real type (float32 for a float package). :meth:`flat` gives each
    one's entries as a flat real array and :meth:`field_index` where a field sits in it, so a
    caller can gather into and scatter out of them with precomputed index arrays.
    """

    def __init__(self, backend: CBackend) -> None:
        m = backend.mod
        lib = m.library()
        N, n = m.N_AGENTS, m.N
        self.backend = backend
        self.real = np.dtype(np.float32 if ctypes.sizeof(m.real) == 4 else np.float64)
        self.x = np.zeros(N * n, dtype=self.real)
        self.state = np.zeros(N, dtype=m.STATE_DTYPE)
        self.filt = np.zeros(N, dtype=m.FILTER_DTYPE)
        self.ctrl = np.zeros(N, dtype=m.CONTROL_DTYPE)
        self.status = np.zeros(N, dtype=np.intc)
        self._fn = getattr(lib, f"{backend.law.design.name}_network_eval")
        p_real = ctypes.POINTER(m.real)
        self._y0 = np.zeros(n + 1, dtype=self.real)       # real*, as x (a float64 one read as garbage)
        self._args = ([self._y0.ctypes.data_as(p_real)] if backend._ref is not None else []) + [
            self.x.ctypes.data_as(p_real), ctypes.c_void_p(self.state.ctypes.data),
            ctypes.c_void_p(self.filt.ctypes.data), ctypes.c_void_p(self.ctrl.ctypes.data),
            self.status.ctypes.data_as(ctypes.POINTER(ctypes.c_int))]

    def __call__(self, t: float) -> int:
        """Evaluate every agent at t on ``x`` and ``state``; the first non-OK status or OK."""
        b = self.backend
        if b._ref is not None:
            b._ref_t[0] = t
            b._ref()
            self._y0[:] = b._ref_y0
        return int(self._fn(t, *self._args))

    def flat(self, name: str) -> np.ndarray:
        """``x``, ``state``, ``filt`` or ``ctrl`` as one flat array of reals (the same memory)."""
        return getattr(self, name).view(self.real).reshape(-1)

    def field_index(self, name: str, field: str, i: int, k: int = 0) -> int:
        """Where entry k of agent i's ``field`` sits in :meth:`flat` of ``name``."""
        arr = getattr(self, name)
        dt = arr.dtype
        size = self.real.itemsize
        return (i * dt.itemsize + dt.fields[field][1]) // size + k


__all__ = ["CBackend", "NetworkCall", "OK"]
