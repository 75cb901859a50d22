"""The generated C as the simulator's law backend: the code that ships is the code simulated.

:class:`CBackend` renders the design exactly as ``synth --plant P`` would
(:func:`synth.emit.render`: the same bytes), writes it once into a cache folder keyed by
the hash of those bytes, and loads the generated Python wrapper from there; the wrapper
builds the shared library with the generated Makefile on first use. Every value the
simulator takes from this backend goes through the wrapper's functions:

* ``filter``/``control``/``step``: the per-agent entry points (``AGENTS[i].*_status``);
* ``network``: ``<name>_network_eval``, every agent in one call, used by the right-hand
  side because one ctypes call per step costs far less than 2 N of them.

The cache folder is ``$SYNTH_CACHE`` or ``<tmp>/synth-cache-<uid>``.
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import tempfile
from pathlib import Path

import numpy as np

from .derive import DerivedLaw
from .errors import GenerationError
from .law_backends import OK, ControlOut


def _cache_root() -> Path:
    env = os.environ.get("SYNTH_CACHE")
    if env:
        return Path(env)
    uid = os.getuid() if hasattr(os, "getuid") else "user"
    return Path(tempfile.gettempdir()) / f"synth-cache-{uid}"


def ensure_package(law: DerivedLaw, precision: str = "double") -> Path:
    """The folder holding the generated package of ``law.design`` (written if missing)."""
    from .emit import render, write_package

    package = render(law.design, precision)
    h = hashlib.sha256()
    for name in sorted(package.files):
        h.update(name.encode() + b"\0" + package.files[name].encode() + b"\0")
    folder = _cache_root() / f"{law.design.name}-n{law.n}-{precision}-{h.hexdigest()[:16]}"
    if not (folder / f"{law.design.name}.py").exists():
        folder.parent.mkdir(parents=True, exist_ok=True)
        write_package(package, folder, force=True)
    return folder


def load_wrapper(folder: Path, name: str):
    """Import the generated wrapper ``<folder>/<name>.py`` under a name unique to the folder."""
    path = Path(folder) / f"{name}.py"
    if not path.exists():
        raise GenerationError(f"{path} is missing; run `synth --plant <spec> --out {folder}`")
    modname = f"_synth_generated_{name}_{hashlib.sha1(str(path.resolve()).encode()).hexdigest()[:10]}"
    spec = importlib.util.spec_from_file_location(modname, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


class CBackend:
    """The law through the generated C wrapper (double precision unless told otherwise)."""
    name = "c"

    def __init__(self, law: DerivedLaw, package: str | Path | None = None,
                 precision: str = "double") -> None:
        self.law = law
        self.folder = Path(package) if package is not None else ensure_package(law, precision)
        self.mod = load_wrapper(self.folder, law.design.name)
        m = self.mod
        if m.N != law.n or m.N_AGENTS != len(law.agents):
            raise GenerationError(f"{self.folder} holds a package for n = {m.N} and {m.N_AGENTS} agents, "
                                  f"not n = {law.n} and {len(law.agents)}; regenerate it")
        for a, w in zip(law.agents, m.AGENTS):
            if tuple(w.neighbors) != tuple(a.neighbors) or w.d != a.d:
                raise GenerationError(f"{self.folder}: agent {a.name} has other neighbours or d; regenerate it")
        m.library()                                 # build now, not inside the first step
        self._agents = m.AGENTS
        self._state = np.zeros(m.N_AGENTS, dtype=m.STATE_DTYPE)
        self._network = getattr(m, f"{law.design.name}_network_eval_status")

    # -- the per-agent protocol (synth.law_backends.LawBackend)
    def filter(self, i, t, yhat, y_nbr):
        st, f = self._agents[i].filter_status(t, yhat, y_nbr)
        return f.nu, f.zbar, f.zeta_filter, st

    def control(self, i, t, x, yhat, theta_hat, chi, nu):
        st, c = self._agents[i].control_status(t, x, yhat, theta_hat, chi, float(nu))
        return ControlOut(c.u, c.ubar, c.chi_dot, c.theta_hat_dot, c.e, c.alpha, c.zeta_track, st)

    def step(self, i, t, dt, x, y_nbr, yhat, theta_hat, chi):
        """One controller sample (RK4 in C, x and y_nbr held): (status, StepResult)."""
        return self._agents[i].step_status(t, dt, x, y_nbr, yhat, theta_hat, chi)

    # -- the whole network in one call
    def network(self, t: float, x: np.ndarray, yhat: np.ndarray, theta_hat: np.ndarray, chi: np.ndarray):
        """``<name>_network_eval``: x and yhat (N x n), theta_hat (N x d_max), chi (N).
        Returns (first non-OK status or OK, NetworkResult)."""
        st = self._state
        st["yhat"] = yhat
        st["theta_hat"] = theta_hat
        st["chi"] = chi
        return self._network(t, x, st)


__all__ = ["CBackend", "ensure_package", "load_wrapper", "OK"]
