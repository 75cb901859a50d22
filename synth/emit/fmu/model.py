"""The variables of one agent's FMU, as data: what modelDescription.xml declares and what the
wrapper's C indexes. Every Float64 variable's value reference is its slot in the wrapper's one
array ``v[]`` (0 is time); the status is the one Int32, after them. The layout is the C API's:
the plant state x, the in-neighbours' filter states in y_nbr order, and under ``leader: input``
the reference y0..y0^(n) for a pinned agent; the parameters are the sample period (a
fixed-step FMU's only: without one, each doStep(h) takes one sample of Ts = h) and the
controller state's start; the outputs are u, the controller state (what neighbours read) and
the status of the last step."""

from __future__ import annotations

from dataclasses import dataclass

from synth.emit.backends.c.api import AgentApi, ApiModel
from synth.errors import SpecError

FMI_VERSIONS = (3, 2)


@dataclass(frozen=True)
class Variable:
    """One scalar of the FMU: its name, value reference, causality and variability."""
    name: str
    vr: int
    causality: str          # input, output, parameter (FMI 3 also: independent)
    variability: str        # continuous, discrete, fixed
    description: str
    start: float | None = None


@dataclass(frozen=True)
class Layout:
    """One agent's FMU: its variables by group and the C offsets of each group in ``v[]``."""
    model_identifier: str
    agent: AgentApi
    n: int
    ts: float | None        # None: no fixed step, each doStep(h) is one sample of Ts = h
    inputs: tuple[Variable, ...]
    parameters: tuple[Variable, ...]
    outputs: tuple[Variable, ...]
    status_vr: int
    offsets: dict

    @property
    def n_real(self) -> int:
        """The Float64 slots of ``v[]``, time included."""
        return self.status_vr

    @property
    def feedthrough(self) -> tuple[Variable, ...]:
        """The outputs the inputs reach at once: u (the step's control at the same instant)."""
        return self.outputs[:1]


def check_fmi(version: int | None) -> None:
    """Refuse an FMI version synth does not write (one line, exit 2)."""
    if version is not None and version not in FMI_VERSIONS:
        raise SpecError(f"unknown FMI version {version!r}; use 3 (FMI 3.0) or 2 (FMI 2.0)", field="--fmi")


def _vars(names, causality, variability, description, first, starts=None) -> tuple[Variable, ...]:
    return tuple(Variable(nm, first + k, causality, variability, description(k),
                          None if starts is None else starts[k]) for k, nm in enumerate(names))


def layout(model: ApiModel, a: AgentApi, ts: float | None, yhat0=None) -> Layout:
    """The variables of agent ``a``'s FMU at sample period ``ts`` (None: the master's
    communication step; then there is no Ts parameter)."""
    n, d, nw = model.n, a.d, model.nw
    groups: dict[str, tuple[Variable, ...]] = {}
    vr = 1
    off: dict[str, int] = {}

    def add(key, names, causality, variability, description, starts=None):
        nonlocal vr
        off[key] = vr
        groups[key] = _vars(names, causality, variability, description, vr, starts)
        vr += len(names)

    def deriv(m: int) -> str:
        return "" if m == 0 else ("'" if m == 1 else f"^({m})")

    add("x", [f"x{k + 1}" for k in range(n)], "input", "continuous",
        lambda k: f"measured plant state x_{{{a.number},{k + 1}}}")
    add("y_nbr", [f"{nb}_yhat{k + 1}" for nb in a.neighbor_names for k in range(n)], "input", "continuous",
        lambda k: f"in-neighbour {a.neighbor_names[k // n]}'s filter state yhat{deriv(k % n)} "
                  f"(its output yhat{k % n + 1})")
    add("y0", [f"y0_{m}" for m in range(n + 1)] if a.y0_input else [], "input", "continuous",
        lambda k: f"the leader's reference y0{deriv(k)} (leader: input)")
    add("ts", ["Ts"] if ts is not None else [], "parameter", "fixed",
        lambda k: "sample period: the fixed step of every doStep", [ts])
    add("yhat0", [f"yhat{k + 1}_start" for k in range(n)], "parameter", "fixed",
        lambda k: f"filter state yhat{deriv(k)} at the start", list(yhat0) if yhat0 is not None else [0.0] * n)
    add("theta0", [f"theta_hat{k + 1}_start" for k in range(d)], "parameter", "fixed",
        lambda k: f"parameter estimate theta_hat_{k + 1} at the start", [0.0] * d)
    add("chi0", ["chi_start"] if a.has_chi else [], "parameter", "fixed",
        lambda k: "Nussbaum argument chi at the start", [0.0])
    add("w0", [f"w{k + 1}_start" for k in range(nw)], "parameter", "fixed",
        lambda k: f"the law's own state w_{k + 1} at the start", [0.0] * nw)
    add("u", ["u"], "output", "continuous", lambda k: f"control input u_{a.number}, held over the sample")
    add("yhat", [f"yhat{k + 1}" for k in range(n)], "output", "discrete",
        lambda k: f"filter state yhat{deriv(k)} (what the agents that hear {a.name} read)")
    add("theta", [f"theta_hat{k + 1}" for k in range(d)], "output", "discrete",
        lambda k: f"parameter estimate theta_hat_{k + 1}")
    add("chi", ["chi"] if a.has_chi else [], "output", "discrete", lambda k: "Nussbaum argument chi")
    add("w", [f"w{k + 1}" for k in range(nw)], "output", "discrete", lambda k: f"the law's own state w_{k + 1}")
    g = groups
    return Layout(model_identifier=a.ident, agent=a, n=n, ts=None if ts is None else float(ts),
                  inputs=g["x"] + g["y_nbr"] + g["y0"],
                  parameters=g["ts"] + g["yhat0"] + g["theta0"] + g["chi0"] + g["w0"],
                  outputs=g["u"] + g["yhat"] + g["theta"] + g["chi"] + g["w"], status_vr=vr,
                  offsets={**off, "end": vr})
