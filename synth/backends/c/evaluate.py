"""``synth eval --backend c``: the law at one point, computed by the generated C.

The package is generated into a cache folder keyed by the spec digest, the order, the
precision and the templates (``$SYNTH_CACHE_DIR``, else ``$XDG_CACHE_HOME/synth``, else
``~/.cache/synth``), built with its own Makefile, and called through its generated
Python wrapper: the same path the simulator and users take.
"""

from __future__ import annotations

import hashlib
import json
import os
from importlib import resources
from pathlib import Path
from types import ModuleType
from typing import Any

from ... import __version__
from ...errors import GenerationError
from ...spec import Design, PlantSpec, load_spec

STATUS = {0: "ok", 1: "performance_violated", 2: "nonfinite_input", 3: "nonfinite_output"}


def cache_root() -> Path:
    if os.environ.get("SYNTH_CACHE_DIR"):
        return Path(os.environ["SYNTH_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "synth"


def _templates_digest() -> str:
    h = hashlib.sha256(__version__.encode())
    root = resources.files("synth.templates")
    for sub in ("c", "python"):
        for entry in sorted(root.joinpath(sub).iterdir(), key=lambda e: e.name):
            if entry.name.endswith(".j2"):
                h.update(entry.name.encode() + b"\0" + entry.read_bytes())
    here = Path(__file__).parent
    for name in ("kernels.py", "config.py", "api.py"):
        h.update((here / name).read_bytes())
    return h.hexdigest()[:12]


def _design(plant: str | Path | PlantSpec | Design, order: int | None) -> Design:
    if isinstance(plant, Design):
        return plant
    spec = plant if isinstance(plant, PlantSpec) else load_spec(plant)
    return spec.at_order(order)


def cached_package(plant: str | Path | PlantSpec | Design, order: int | None = None,
                   precision: str = "double") -> ModuleType:
    """The generated, built and imported wrapper module for ``plant`` at ``order``."""
    from ...emit import generate
    from ..python import load_wrapper
    design = _design(plant, order)
    key = f"{design.name}-{design.digest[:16]}-n{design.n}-{precision}-{_templates_digest()}"
    folder = cache_root() / key
    manifest = folder / "manifest.json"
    fresh = False
    try:
        m = json.loads(manifest.read_text(encoding="utf-8"))
        fresh = m.get("spec_digest") == design.digest and m.get("order") == design.n
    except (OSError, ValueError):
        pass
    if not fresh:
        generate(design, out=folder, precision=precision, force=True)
    module = load_wrapper(folder)
    module.build()
    return module


class CAgentBackend:
    """One agent of the generated C, shaped like :class:`synth.evaluate.AgentBackend`.

    The C zeroes its outputs on a non-OK status; to keep the status visible to callers that
    judge the raw outputs, a NONFINITE_OUTPUT result is reported with NaN outputs.
    """

    def __init__(self, module: ModuleType, index: int) -> None:
        self.module = module
        self.agent = module.AGENTS[index]

    def filter(self, t, yhat, y_nbr):
        status, r = self.agent.filter_status(t, yhat, y_nbr)
        if status == self.module.NONFINITE_OUTPUT:
            return float("nan"), r.zbar, r.zeta_filter
        return r.nu, r.zbar, r.zeta_filter

    def control(self, t, x, yhat, theta_hat, chi, nu):
        status, r = self.agent.control_status(t, x, yhat, theta_hat, chi, nu)
        if status == self.module.NONFINITE_OUTPUT:
            nan = float("nan")
            return nan, nan, nan, [nan] * self.agent.d, r.e, r.alpha, r.zeta_track
        return r.u, r.ubar, r.chi_dot, r.theta_hat_dot, r.e, r.alpha, r.zeta_track


def c_agent_backend(design: Design, index: int) -> CAgentBackend:
    """Agent ``index`` (0-based) of ``design`` through the generated C (double)."""
    return CAgentBackend(cached_package(design), index)


def evaluate_c(plant: str | Path | PlantSpec | Design, order: int | None, agent_index: int,
               point: str | Path | dict) -> dict[str, Any]:
    """``synth eval --backend c``: filter then control of agent ``agent_index`` (1-based).

    ``point`` is a JSON file or a dict in the format of :func:`synth.evaluate.load_point`.
    Returns exactly the keys nu, u, ubar, chi_dot, theta_hat_dot, e, alpha, zbar,
    zeta_filter, zeta_track, status (a lowercase status name), all values from the C.
    """
    from ...derive import derive
    from ...errors import SpecError
    from ...evaluate import load_point
    design = _design(plant, order)
    if not 1 <= agent_index <= design.N:
        raise SpecError(f"agent {agent_index} does not exist; use 1..{design.N}", field="--agent")
    law = derive(design).agents[agent_index - 1]
    pt = load_point(point, law)
    module = cached_package(design)
    agent = module.AGENTS[agent_index - 1]
    fstatus, f = agent.filter_status(pt.t, pt.yhat, pt.y_nbr)
    if fstatus == module.NONFINITE_INPUT:
        status, c = fstatus, None
    else:
        cstatus, c = agent.control_status(pt.t, pt.x, pt.yhat, pt.theta_hat, pt.chi, f)
        # One verdict for the pair, as `synth eval` defines it: a non-finite input first,
        # then a funnel left (by either zeta), then an overflow.
        both = {fstatus, cstatus}
        status = next((s for s in (module.NONFINITE_INPUT, module.PERFORMANCE_VIOLATED,
                                   module.NONFINITE_OUTPUT) if s in both), module.OK)
    if status not in STATUS:
        raise GenerationError(f"the generated C returned the unknown status {status}")
    ok = status == module.OK
    n, d = design.n, agent.d
    zeros = lambda k: [0.0] * k  # noqa: E731
    return {
        "nu": float(f.nu) if ok else 0.0,
        "u": float(c.u) if ok else 0.0,
        "ubar": float(c.ubar) if ok else 0.0,
        "chi_dot": float(c.chi_dot) if ok else 0.0,
        "theta_hat_dot": [float(v) for v in c.theta_hat_dot] if ok else zeros(d),
        "e": [float(v) for v in c.e] if ok else zeros(n),
        "alpha": [float(v) for v in c.alpha] if ok else zeros(n - 1),
        "zbar": float(f.zbar),
        "zeta_filter": float(f.zeta_filter),
        "zeta_track": float(c.zeta_track) if c is not None else 0.0,
        "status": STATUS[status],
    }
