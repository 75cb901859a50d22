"""The shape of the generated C API: names, sizes and kernels per agent.

:func:`api_model` turns a :class:`~synth.derive.DerivedLaw` into a frozen
:class:`ApiModel` that the templates render. All identifiers are built here from the
plant and agent names, which :mod:`synth.spec` has already checked to be C identifiers;
this module checks that the names it derives from them do not collide.
"""

from __future__ import annotations

from dataclasses import dataclass

from synth import families
from synth.emit.backends.c.config import Precision
from synth.emit.backends.c.kernels import Kernel, PieceUnit, PrintedKernels, print_kernels
from synth.errors import GenerationError
from synth.law.backstepping import DerivedLaw
from synth.law.strategies import GAIN_MIN


@dataclass(frozen=True)
class AgentApi:
    """The entry points of one agent: ``<ident>_filter``, ``<ident>_control``, ``<ident>_step``."""
    index: int                      # 0-based
    number: int                     # 1-based, as in the paper and `synth eval --agent`
    name: str
    ident: str                      # C prefix of the agent's functions: <plant>_<agent>
    macro: str                      # macro prefix: <PLANT>_<AGENT>
    d: int
    n: int                          # order of the plant
    neighbors: tuple[int, ...]      # 0-based in-neighbours, in y_nbr order
    neighbor_names: tuple[str, ...]
    weights: tuple[float, ...]
    b: float
    y_nbr_len: int
    y0_input: bool                  # pinned under `leader: input`: filter and step take y0[N+1]
    has_chi: bool                   # the law's Nussbaum gain: chi is a state, chi_dot an output
    filter_kernel: Kernel
    control_kernel: Kernel
    kernels: PrintedKernels         # this agent's kernels only: its file is one translation unit
    nw: int = 0                     # the family's extra controller states w (Family.step_states)
    u_max: float | None = None      # the agent's actuator limit (Design.u_max_of): its own or the global one
    u_max_literal: str = ""         # u_max as a C literal of the package's precision ("" without a limit)

    @property
    def file(self) -> str:
        """The agent's C file, ``<plant>_<agent>.c``."""
        return f"{self.ident}.c"

    @property
    def units(self) -> tuple[PieceUnit, ...]:
        """The extra translation units of a split control kernel (the high orders)."""
        return self.kernels.units

    def unit_file(self, unit: PieceUnit) -> str:
        """The C file of one of :attr:`units`, ``<plant>_<agent>_k<N>.c``."""
        return f"{self.ident}_k{unit.index}.c"

    @property
    def files(self) -> tuple[str, ...]:
        """Every C file of this agent: what a node compiles and links (with the header)."""
        return (self.file,) + tuple(self.unit_file(u) for u in self.units)

    @property
    def b_python(self) -> str:
        return repr(float(self.b))

    @property
    def control_checks(self) -> tuple[str, ...]:
        """The control outputs the kernel writes, as C lvalues (unused slots excluded)."""
        return (("out->u", "out->ubar") + (("out->chi_dot",) if self.has_chi else ())
                + tuple(f"out->theta_hat_dot[{k}]" for k in range(self.d))
                + tuple(f"out->e[{k}]" for k in range(self.n))
                + tuple(f"out->alpha[{k}]" for k in range(self.n - 1))
                + tuple(f"out->w_dot[{k}]" for k in range(self.nw)))


@dataclass(frozen=True)
class ApiModel:
    """Everything the C and Python templates need, and nothing they must compute."""
    prefix: str                     # P: the plant name, prefix of every C symbol
    macro: str                      # M: P in upper case, prefix of every macro
    source: str                     # spec file name
    n: int
    precision: Precision
    agents: tuple[AgentApi, ...]
    u_max: float | None
    leader_input: bool = False      # `leader: input`: network_eval takes y0[N+1] too
    filter_law: str = "proof"       # Design.filter_law: stated in the header and the manifest
    family: str = "paper"           # Design.law: the tracking-law family (synth.families)
    saturation: str = ""            # Design.law_saturation: its saturation strategy, "" for none

    @property
    def has_u_max(self) -> bool:
        """Some agent has an actuator limit: the control result then carries ``u_command``."""
        return any(a.u_max is not None for a in self.agents)

    @property
    def c_files(self) -> tuple[str, ...]:
        """Every C file of the package: one per agent, then the network and status files."""
        return tuple(f for a in self.agents for f in a.files) + (f"{self.prefix}_sim.c", f"{self.prefix}_status.c")

    @property
    def has_chi(self) -> bool:
        """The law has a Nussbaum gain: chi is a controller state and chi_dot an output."""
        return families.of(self.family, self.saturation).has_chi

    @property
    def nw(self) -> int:
        """The length of the family's extra state ``w`` (0: the state and result have no w)."""
        return families.of(self.family, self.saturation).nw(self.n)

    @property
    def step_states(self) -> tuple[str, ...]:
        return families.of(self.family, self.saturation).step_states

    @property
    def d_max(self) -> int:
        return max(a.d for a in self.agents)

    @property
    def alpha_len(self) -> int:
        return max(self.n - 1, 1)   # n = 1 keeps one unused slot: C has no zero-length arrays

    @property
    def y_nbr_max(self) -> int:
        return max(a.y_nbr_len for a in self.agents)

    @property
    def theta_hat_len(self) -> int:
        return sum(a.d for a in self.agents)

    def context(self, banner: str) -> dict:
        """The template context; ``banner`` is the "generated by ..." line."""
        p = self.precision
        return {
            "banner": banner, "P": self.prefix, "M": self.macro, "n": self.n,
            "precision": p.name, "real": p.c_type, "math": p.math, "agents": self.agents,
            "max_file_len": max(len(f) for f in self.c_files),
            "d_max": self.d_max, "alpha_len": self.alpha_len, "y_nbr_max": self.y_nbr_max,
            "theta_hat_len": self.theta_hat_len, "u_max": self.u_max, "has_u_max": self.has_u_max,
            "leader_input": self.leader_input,
            "filter_law": self.filter_law, "family": self.family, "has_chi": self.has_chi,
            "nw": self.nw, "step_states": self.step_states, "saturation": self.saturation,
            "w_names": families.of(self.family, self.saturation).w_names(self.n),
            "family_summary": families.of(self.family, self.saturation).summary,
            "family_certificate": families.of(self.family, self.saturation).certificate, "gain_min": f"{GAIN_MIN:g}",
            "u_max_literal": p.literal(self.u_max) if self.u_max is not None else "",
            "u_max_python": repr(self.u_max) if self.u_max is not None else "None",
            "u_limits_python": "(" + "".join(f"{a.u_max!r}, " if a.u_max is not None else "None, "
                                             for a in self.agents) + ")",
            "finite_sum": finite_sum, "lit": p.literal,
        }


def finite_sum(values: tuple[str, ...], indent: int = 10) -> str:
    """C text of the sum of ``v - v`` over ``values``: 0 when all are finite, NaN otherwise.

    One pair of terms per line, the pairs summed in order: short dependency chains and a
    readable listing.
    """
    terms = [f"({v} - {v})" for v in values]
    if not terms:
        return "0"
    pairs = [" + ".join(terms[i:i + 2]) for i in range(0, len(terms), 2)]
    if len(pairs) == 1:
        return pairs[0]
    return ("\n" + " " * indent + "+ ").join(f"({p})" if " + " in p else p for p in pairs)


def api_model(law: DerivedLaw, prec: Precision, funnel_bound: float = 1.0, bound_operands: bool = False) -> ApiModel:
    """Print the kernels of ``law`` and lay out the API of every agent; the kernels' funnel guards
    test |zeta| < ``funnel_bound`` (synth --proof eva: the spec's proof.zeta, else 1), and with
    ``bound_operands`` (synth --proof eva) every factor against a bound (backends/c/guards.py)."""
    design = law.design
    prefix = design.name
    names = [a.name for a in design.agents]
    agents = []
    for a in law.agents:
        lim = design.u_max_of(a.index)
        # Printed per agent, so that each agent's file holds its own kernels: agents that share
        # a kernel get a static copy each, and a node links nothing of another agent. The pieces
        # of a split kernel are the agent's too: external, but under the agent's prefix.
        kernels = print_kernels([a.filter_kernel, a.control], prefix, prec,
                                owners={f.name(): f"agent {a.name!r}" for f in (a.filter_kernel, a.control)},
                                unit_prefix=f"{prefix}_{a.name}", funnel_bound=funnel_bound,
                                bound_operands=bound_operands)
        agents.append(AgentApi(
            index=a.index, number=a.index + 1, name=a.name, ident=f"{prefix}_{a.name}",
            macro=f"{prefix}_{a.name}".upper(), d=a.d, neighbors=tuple(a.neighbors),
            neighbor_names=tuple(names[j] for j in a.neighbors), weights=tuple(a.weights), b=a.b,
            y_nbr_len=len(a.neighbors) * design.n, filter_kernel=kernels[a.filter_kernel.name()],
            y0_input=a.y0_input, has_chi=families.of(design.law, design.law_saturation).has_chi,
            control_kernel=kernels[a.control.name()], kernels=kernels, n=design.n, nw=a.nw,
            u_max=lim, u_max_literal=prec.literal(lim) if lim is not None else ""))
    model = ApiModel(prefix=prefix, macro=prefix.upper(), source=design.source, n=design.n,
                     precision=prec, agents=tuple(agents), u_max=design.u_max,
                     leader_input=any(a.y0_input for a in agents), filter_law=design.filter_law,
                     family=design.law, saturation=design.law_saturation)
    _check_names(model)
    return model


_GLOBAL_MACROS = ("H", "NOINLINE", "N", "N_AGENTS", "X_LEN", "D_MAX", "ALPHA_LEN", "Y_NBR_MAX", "THETA_HAT_LEN", "NW",
                  "Y0_LEN", "U_MAX", "OK", "PERFORMANCE_VIOLATED", "NONFINITE_INPUT", "NONFINITE_OUTPUT")
_AGENT_MACROS = ("INDEX", "D", "N_NBR", "Y_NBR_LEN", "U_MAX")
_GLOBAL_SYMBOLS = ("real", "status", "state", "filter_out", "control_out", "status_name", "network_eval",
                   "control_withdrawn", "nonfinite_sum", "or_zero", "failure_status", "guard_status", "bounded",
                   "filter_inputs_finite", "control_inputs_finite", "step_inputs_finite", "filter_fail", "reference_at",
                   "filter_finish", "control_fail", "derivative", "advance", "stage_status", "step_fail",
                   "step", "trigger", "trigger_params", "trigger_state")
_AGENT_SYMBOLS = ("filter", "control", "step", "trigger")


def _check_names(model: ApiModel) -> None:
    """Refuse agent names whose C symbols or macros would collide (e.g. agent1 and AGENT1)."""
    seen: dict[str, str] = {}

    def claim(name: str, owner: str) -> None:
        if name in seen and seen[name] != owner:
            raise GenerationError(f"the C name {name} would belong to both {seen[name]} and {owner}; "
                                  "rename one of them in the spec")
        seen[name] = owner

    for m in _GLOBAL_MACROS:
        claim(f"{model.macro}_{m}", "the plant")
    for s in _GLOBAL_SYMBOLS:
        claim(f"{model.prefix}_{s}", "the plant")
    for a in model.agents:
        for k in a.kernels.kernels:
            claim(k.c_name, "the plant")
    for a in model.agents:
        owner = f"agent {a.name!r}"
        for m in _AGENT_MACROS:
            claim(f"{a.macro}_{m}", owner)
        for s in _AGENT_SYMBOLS:
            claim(f"{a.ident}_{s}", owner)
        for u in a.units:
            for proto in u.prototypes:
                claim(proto.split("(", 1)[0].split()[-1], owner)
    files: dict[str, str] = {}
    agent_files = [(f, f"agent {a.name!r}") for a in model.agents for f in a.files]
    for name, owner in agent_files + [(f, "the plant") for f in model.c_files[len(agent_files):]]:
        # case-folded: the package must also unpack on a case-insensitive file system
        if name.lower() in files:
            raise GenerationError(f"the C file {name} would belong to both {files[name.lower()]} and {owner}; "
                                  "rename the agent in the spec")
        files[name.lower()] = owner
