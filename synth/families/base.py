"""What a tracking-law family states: its steps, its controller states and its certificate."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

# The error transforms and input channels the one recursion knows (synth.law.strategies
# implements each). Data here, so that the spec stage can read a family without the law stage.
TRANSFORMS = ("identity", "ppc", "funnels")
CHANNELS = ("known-gain", "nussbaum", "known-sign")
# The recursions: the tuning-function backstepping (with a transform and a channel above), or the
# low-complexity funnel chain of Bechlioulis and Rovithakis (transform "funnels", channel "known-sign"),
# or the command-filtered backstepping of Farrell, Polycarpou, Sharma and Dong (transform "identity",
# channel "known-gain"), whose filters and compensating signals are controller states.
RECURSIONS = ("tuning-functions", "low-complexity", "command-filtered")


@dataclass(frozen=True)
class Family:
    """One tracking law that makes x_{i,1} follow the filter's yhat_i.

    Attributes
    ----------
    name : str
        What ``law:`` in a spec says.
    summary : str
        One line for listings and the report.
    transform : str
        Step 1's error transform, one of :data:`TRANSFORMS`: ``identity`` (e_1 = x_1 - yhat)
        or ``ppc`` (the paper's funnel transform); :mod:`synth.law.strategies` implements them.
    channel : str
        How ubar becomes u, one of :data:`CHANNELS`: ``known-gain`` (u = -ubar / b_i) or
        ``nussbaum`` (u = N(chi) ubar).
    states : tuple of str
        The controller's own states: ``yhat`` (the filter chain), ``theta_hat`` and, for the
        Nussbaum channel only, ``chi``.
    steps : tuple of str
        The law in words and formulas, step by step (the report prints them).
    certificate : str
        The Lyapunov identity the law satisfies, plain text.
    certificate_tex : str
        The same identity in LaTeX.
    params : mapping
        The parameters a ``law: {family: NAME, ...}`` mapping may set, with their defaults.
    recursion : str
        ``tuning-functions`` (the default), ``low-complexity`` or ``command-filtered``, one of
        :data:`RECURSIONS`.
    takes_funnels : bool
        The mapping may give ``funnels: [{p0, pinf}, ...]``, one per step.
    positive : tuple of str
        The parameters that must be > 0 (the spec refuses others, naming the field).
    meanings : mapping
        What each of ``params`` means and its range, one line each (the spec reference prints them).
    step_states : tuple of str
        The controller's extra states of each step k = 1..n-1, in the order the C state's
        ``w`` vector stores them (step 1's first): ``w`` has ``len(step_states) * (n - 1)``
        entries and the law returns their derivative ``w_dot``. Empty for a law whose only
        states are yhat, theta_hat and chi (its C has no ``w``).
    saturation : str
        The saturation strategy (``law: {family: F, saturation: S}``; :mod:`synth.families.saturation`),
        "" for none. ``auxiliary`` appends its n states lambda_1..lambda_n to ``w``.
    """
    name: str
    summary: str
    transform: str
    channel: str
    states: tuple[str, ...]
    steps: tuple[str, ...]
    certificate: str
    certificate_tex: str
    params: Mapping[str, float] = field(default_factory=dict)
    recursion: str = "tuning-functions"
    takes_funnels: bool = False
    positive: tuple[str, ...] = ()
    step_states: tuple[str, ...] = ()
    saturation: str = ""
    meanings: Mapping[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.transform not in TRANSFORMS or self.channel not in CHANNELS:
            raise ValueError(f"family {self.name!r}: transform {self.transform!r} or channel {self.channel!r} "
                             f"is not one of {TRANSFORMS} and {CHANNELS}")
        if self.recursion not in RECURSIONS or (self.recursion == "low-complexity") != (self.transform == "funnels"):
            raise ValueError(f"family {self.name!r}: recursion {self.recursion!r} does not fit transform "
                             f"{self.transform!r}")
        want = (("yhat",) + (("theta_hat",) if self.adapts else ()) + (("chi",) if self.has_chi else ())
                + (("w",) if self.step_states or self.saturation == "auxiliary" else ()))
        if self.states != want:
            raise ValueError(f"family {self.name!r}: states {self.states} do not match its channel ({want})")

    @property
    def has_chi(self) -> bool:
        """The Nussbaum channel's chi is a controller state; the known gain has none."""
        return self.channel == "nussbaum"

    @property
    def adapts(self) -> bool:
        """The law estimates theta (theta_hat' = Gamma tau_n); the low-complexity law does not."""
        return self.recursion in ("tuning-functions", "command-filtered")

    def nw(self, n: int) -> int:
        """The length of the extra state vector ``w`` at order n (0: the law has none)."""
        return len(self.step_states) * (n - 1) + len(self._saturation_states(n))

    def _saturation_states(self, n: int) -> tuple[str, ...]:
        """The states ``saturation: auxiliary`` appends to ``w``: lambda_1..lambda_n on the
        tuning-function recursion, the last compensator xi_n on the command-filtered one."""
        if self.saturation != "auxiliary":
            return ()
        if self.recursion == "command-filtered":
            return (f"xi{n}",)
        return tuple(f"lambda{k}" for k in range(1, n + 1))

    def w_names(self, n: int) -> tuple[str, ...]:
        """The names of the entries of ``w`` at order n: the step states, step 1's first, then
        the states of ``saturation: auxiliary``."""
        steps = tuple(f"{s}{k}" for k in range(1, n) for s in self.step_states)
        return steps + self._saturation_states(n)

    @property
    def needs_gain(self) -> bool:
        """The spec must give every agent ``gain:``."""
        return self.channel == "known-gain"

    @property
    def reads_gain(self) -> bool:
        """The law reads the agent's ``gain:`` where given: the known gain divides ubar, and the
        known-sign channel takes its sign (one control kernel per distinct gain)."""
        return self.channel in ("known-gain", "known-sign")

    @property
    def has_funnel(self) -> bool:
        """The law itself keeps |x_1 - yhat| < beta_2 (zeta_track is its coordinate)."""
        return self.transform in ("ppc", "funnels")
