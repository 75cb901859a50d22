"""What composes with what: every command against every spec feature, in one table.

A feature owns its refusals (STYLE): where a command cannot apply a feature of the spec or of
its options, the reason is written here once, and every command calls :func:`require` up
front, before any derivation, build or run. A pair the table refuses is one line naming both
(a :class:`synth.errors.SpecError`, exit 2); a pair it does not refuse is applied, or has no
bearing on the command (``n/a``: a report of the law has no packets to delay). Nothing is
dropped silently. ``docs/composition.md`` shows the table (written from :func:`matrix` by
docs/_ext/synth_reference.py), and tests/test_composition.py walks it.

Commands are keys of :data:`COMMANDS`; features are keys of :func:`features` (one per law
family of :mod:`synth.families`, the network, each leader mode, measurement noise, ``u_max``
and each precision). :func:`design_features` reads them off a design and a command's options.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, replace

from synth import families
from synth.errors import SpecError

APPLIED, REFUSED, NA = "applied", "refused", "n/a"


@dataclass(frozen=True)
class Cell:
    """One pair of the table: ``kind`` is applied, refused or n/a; ``note`` says how or why."""
    kind: str
    note: str = ""


# command key -> how a user writes it (the label of its row and of its refusals)
COMMANDS: dict[str, str] = {
    "generate": "synth --plant (generate)",
    "node-dds": "synth --plant --node dds",
    "report": "synth report",
    "eval": "synth eval",
    "bounds": "synth bounds",
    "simulate": "synth simulate (continuous time)",
    "simulate-sampled": "synth simulate --sample-period",
    "sample-period": "synth sample-period",
    "pil": "synth pil",
    "compare": "synth compare",
    "tune": "synth tune",
    "campaign": "synth campaign (continuous time)",
    "campaign-sampled": "synth campaign with draws.sample_period",
    "deploy-test": "synth deploy-test",
    "api-control": "synth.control (python-control blocks)",
    "fmu": "synth --plant --fmu",
    "fmu-test": "synth fmu-test",
}

# The spec features besides the law families: key -> (label, the field that names it)
_OTHER_FEATURES: dict[str, tuple[str, str]] = {
    "network": ("a network", "simulation.network"),
    "leader-expression": ("leader: an expression of t", "leader"),
    "leader-input": ("leader: input", "leader"),
    "noise": ("measurement noise", "measurement_noise"),
    "u_max": ("u_max", "u_max"),
    "double": ("precision double", "--precision"),
    "float": ("precision float", "--precision"),
    "mcap": ("--mcap (the record as MCAP)", "--mcap"),
    "ros2": ("ROS 2 on the wire", "--ros2"),
    "trigger": ("an event trigger", "simulation.network.trigger"),
}


def features() -> dict[str, tuple[str, str]]:
    """Every feature: key -> (label, field). A law family's key is ``law:<name>``."""
    return {**{f"law:{name}": (f"law: {name}", "law") for name in families.names()}, **_OTHER_FEATURES}


_NO_PACKETS = "the command derives or writes the law; a network acts only on a sampled run's packets"
_CONTINUOUS_NET = ("a network carries the packets of sampled controllers and a continuous-time run has none; "
                   "give --sample-period Ts to run it networked")
_NO_NOISE = "the command takes no measurement noise (only a sampled run does: the Python API or a campaign)"
_DOUBLE_ONLY = "the command has no --precision: it runs the double build"
_NO_MCAP = "the command has no --mcap: it keeps no record of a run over time"
_NO_MCAP_CELLS = {(c, "mcap"): Cell(NA, _NO_MCAP) for c in ("generate", "node-dds", "report", "eval", "bounds", "fmu")}
_NO_DDS = "the command runs no DDS nodes: it has no --ros2"

# Every pair that is not applied as it stands; absent pairs are applied.
_CELLS: dict[tuple[str, str], Cell] = {
    # generate: the law and its C; the run-time features have no bearing
    ("generate", "network"): Cell(NA, _NO_PACKETS),
    ("generate", "noise"): Cell(NA, _NO_NOISE),
    ("node-dds", "network"): Cell(NA, "the nodes exchange samples over DDS; a network model is what "
                                  "synth simulate --sample-period emulates"),
    ("node-dds", "noise"): Cell(NA, _NO_NOISE),
    ("node-dds", "leader-input"): Cell(APPLIED, "the pinned nodes read y0..y0^(n) from the topic "
                                       "<name>_leader, which whatever makes the reference publishes"),
    ("node-dds", "float"): Cell(REFUSED, "the DDS nodes are generated in double precision; drop --precision float"),
    ("report", "network"): Cell(NA, _NO_PACKETS),
    ("report", "noise"): Cell(NA, _NO_NOISE),
    ("report", "double"): Cell(NA, "a report of the law has no precision"),
    ("report", "float"): Cell(NA, "a report of the law has no precision"),
    ("eval", "network"): Cell(NA, "one agent's law at one point; a network acts between samples"),
    ("eval", "noise"): Cell(NA, "the point is what the law reads; add noise to it yourself"),
    ("eval", "float"): Cell(NA, "synth eval has no --precision: --backend c evaluates the double build"),
    ("bounds", "network"): Cell(NA, _NO_PACKETS),
    ("bounds", "noise"): Cell(NA, _NO_NOISE),
    ("bounds", "double"): Cell(NA, "the bounds have no precision"),
    ("bounds", "float"): Cell(NA, "the bounds have no precision"),
    ("simulate", "network"): Cell(REFUSED, _CONTINUOUS_NET),
    ("simulate", "noise"): Cell(REFUSED, "measurement noise is added where the controllers sample x: give a "
                                "sample period too"),
    ("simulate", "float"): Cell(NA, _DOUBLE_ONLY + " (the Python API's backend_options may ask for float)"),
    ("simulate-sampled", "network"): Cell(APPLIED, "the networked sampled loop: delays, losses, send "
                                          "periods and clocks; the console line says so"),
    ("simulate-sampled", "noise"): Cell(APPLIED, "Python API only (measurement_noise=); not with a network"),
    ("simulate-sampled", "float"): Cell(NA, _DOUBLE_ONLY + " (the Python API's backend_options may ask for float)"),
    ("sample-period", "network"): Cell(APPLIED, "every simulation of the search runs networked"),
    ("sample-period", "noise"): Cell(NA, _NO_NOISE),
    ("pil", "network"): Cell(REFUSED, "the target's harness steps every agent at once with its neighbours' "
                             "current filter states, so delays and losses are not emulated; drop "
                             "simulation.network, or run it on the host with synth simulate --sample-period"),
    ("pil", "noise"): Cell(NA, _NO_NOISE),
    ("compare", "network"): Cell(REFUSED, "synth compare runs continuous-time loops, which have no packets; "
                                 "drop simulation.network from the specs, or run each networked with synth "
                                 "simulate --sample-period"),
    ("compare", "noise"): Cell(NA, _NO_NOISE),
    ("compare", "float"): Cell(NA, "compare simulates the double build and measures .text in float itself"),
    ("tune", "network"): Cell(REFUSED, "synth tune scores continuous-time runs, which have no packets; drop "
                              "simulation.network, tune without it, then check the tuned spec networked with "
                              "synth simulate --sample-period"),
    ("tune", "noise"): Cell(NA, _NO_NOISE),
    ("tune", "float"): Cell(NA, "synth tune simulates the double build; the tuned spec generates either precision"),
    ("campaign", "network"): Cell(REFUSED, "a network carries the packets of sampled controllers: give "
                                  "draws.sample_period (or sweep it)"),
    ("campaign", "noise"): Cell(REFUSED, "measurement noise is added where the controllers sample x: give "
                                "draws.sample_period (or sweep it)"),
    ("campaign", "float"): Cell(NA, "a campaign runs the double build"),
    ("campaign-sampled", "network"): Cell(APPLIED, "the spec's network, with draws.network and the swept "
                                          "network.* values on every edge"),
    ("campaign-sampled", "noise"): Cell(APPLIED, "draws.noise; not with a network"),
    ("campaign-sampled", "float"): Cell(NA, "a campaign runs the double build"),
    ("deploy-test", "network"): Cell(REFUSED, "deploy-test runs the nodes in lock-step over loopback DDS and "
                                     "emulates no delay, loss, send period or own clock (an event trigger "
                                     "alone it runs), so it would agree with a run the spec does "
                                     "not describe; drop them from simulation.network, or run it with synth "
                                     "simulate --sample-period"),
    ("deploy-test", "noise"): Cell(NA, _NO_NOISE),
    ("deploy-test", "leader-input"): Cell(APPLIED, "the plant process publishes simulation.reference on "
                                          "<name>_leader, the host's own bits"),
    ("deploy-test", "float"): Cell(NA, "deploy-test runs the double build (the DDS nodes are double)"),
    ("api-control", "network"): Cell(REFUSED, "synth.control's blocks are continuous-time controllers, which "
                                     "have no packets; drop simulation.network, or interconnect "
                                     "controller() blocks (one agent each) with your own delays"),
    ("api-control", "noise"): Cell(NA, "add noise to the blocks' inputs in your own interconnection"),
    ("api-control", "leader-input"): Cell(REFUSED, "synth.control's blocks evaluate the leader's y0(t) in the "
                                          "C and have no reference input; give the leader as an expression of "
                                          "t, or simulate leader: input with synth.simulate"),
    ("api-control", "float"): Cell(NA, "synth.control wraps the double build"),
    ("fmu", "network"): Cell(NA, _NO_PACKETS),
    ("fmu", "noise"): Cell(NA, _NO_NOISE),
    ("fmu", "leader-input"): Cell(APPLIED, "a pinned agent's FMU takes the reference y0..y0^(n) as its inputs "
                                  "y0_0..y0_n"),
    ("fmu", "float"): Cell(REFUSED, "an FMU exchanges FMI's Float64 and wraps the double build; drop "
                           "--precision float"),
    ("fmu-test", "network"): Cell(REFUSED, "fmu-test steps every FMU at each sample with its neighbours' "
                                  "current filter states and emulates no delay or loss; drop simulation.network, "
                                  "or run it with synth simulate --sample-period"),
    ("fmu-test", "noise"): Cell(NA, _NO_NOISE),
    ("fmu-test", "leader-input"): Cell(APPLIED, "the FMUs' y0 inputs get simulation.reference, the host's own bits"),
    ("fmu-test", "float"): Cell(NA, "fmu-test runs the double build (the FMUs are double)"),
    ("fmu-test", "mcap"): Cell(APPLIED, "<case>.mcap of what the FMUs and the plants did, beside summary.json"),
    # --mcap: the commands that keep a run's record over time write it (synth.mcap_log)
    **_NO_MCAP_CELLS,
    ("sample-period", "mcap"): Cell(NA, "the command has no --mcap: its search keeps no run's record; simulate "
                                    "the period it finds with synth simulate --sample-period Ts --mcap"),
    ("compare", "mcap"): Cell(NA, "the command has no --mcap: simulate a law of the comparison with synth "
                              "simulate --mcap"),
    ("tune", "mcap"): Cell(NA, "the command has no --mcap: simulate the tuned spec with synth simulate --mcap"),
    ("campaign", "mcap"): Cell(NA, "the command has no --mcap: a campaign stores each sample's figures, not "
                               "its trajectory"),
    ("campaign-sampled", "mcap"): Cell(NA, "the command has no --mcap: a campaign stores each sample's "
                                       "figures, not its trajectory"),
    ("api-control", "mcap"): Cell(NA, "python-control's simulation results are the caller's to log"),
    ("simulate", "mcap"): Cell(APPLIED, "<case>.mcap beside <case>.npz: the same arrays, one channel per "
                               "agent and signal"),
    ("simulate-sampled", "mcap"): Cell(APPLIED, "<case>.mcap beside <case>.npz, stamped at the samples"),
    ("pil", "mcap"): Cell(APPLIED, "<case>.mcap of the PIL run beside its <case>.npz"),
    ("deploy-test", "mcap"): Cell(APPLIED, "<case>.mcap of what the nodes and the plant process logged "
                                  "(needs --out)"),
    # --ros2: the DDS nodes' topics and type named as ROS 2's; only the commands with DDS nodes take it
    ("generate", "ros2"): Cell(REFUSED, "--ros2 names the DDS nodes' topics and type: give --node dds too"),
    ("node-dds", "ros2"): Cell(APPLIED, "topics rt/<namespace>/<agent>/state and .../plant, type "
                               "<name>_msgs::msg::dds_::Sample_ (XCDR1), and the package <name>_msgs with its .msg"),
    ("deploy-test", "ros2"): Cell(APPLIED, "the nodes and the plant process on the ROS 2 topics, in the default "
                                  "partition (the run's token and sender filter keep runs apart)"),
    ("fmu", "ros2"): Cell(APPLIED, "with --node dds: the FMUs beside nodes on the ROS 2 topics (the FMUs "
                          "wrap the same step(); --ros2 names only the nodes' wire)"),
    **{(c, "ros2"): Cell(NA, _NO_DDS) for c in ("report", "eval", "bounds", "fmu-test", "simulate",
                                                "simulate-sampled", "sample-period", "pil", "compare", "tune",
                                                "campaign", "campaign-sampled", "api-control")},
}

# An event trigger (a network whose only departure from the synchronous run is when it sends) is
# what a network is to every command, except where it is run as such: the networked loop, the DDS
# nodes in lock-step (each node's <P>_<agent>_trigger; the plant relays the values sent).
_CELLS.update({(c, "trigger"): _CELLS.get((c, "network"), Cell(APPLIED)) for c in COMMANDS})
_CELLS.update({
    ("simulate-sampled", "trigger"): Cell(APPLIED, "each edge's trigger is the sender's generated "
                                      "<name>_<agent>_trigger(), in the compiled loop for a trigger alone, in the "
                                      "networked loop with delay, loss, send period or own clock; the summary "
                                      "counts the packets"),
    ("deploy-test", "trigger"): Cell(APPLIED, "lock-step: each node runs its <name>_<agent>_trigger() and flags "
                                 "its reply, the plant relays the values last sent; compared with the host's "
                                 "networked run, packets per edge too (not with --free-run)"),
    ("pil", "trigger"): Cell(APPLIED, "on the target: the harness runs each sender's <name>_<agent>_trigger() "
                         "per out-edge and steps each agent with the values last sent; compared with the "
                         "host's networked run, packets per edge too (with --agents all)"),
})

# Pairs of features that do not combine in any command that takes both.
_CONFLICTS: dict[frozenset[str], str] = {
    frozenset({"noise", "network"}): "measurement noise is not modelled in a networked run; drop one of the two",
    frozenset({"noise", "trigger"}): "measurement noise is not modelled in a networked run; drop one of the two",
    frozenset({"ros2", "leader-input"}): "the ROS 2 wire of the nodes has no reference topic: give the leader as an "
                                         "expression of t, or drop --ros2",
}


def cell(command: str, feature: str) -> Cell:
    """The table's pair (command, feature)."""
    if command not in COMMANDS:
        raise KeyError(f"no command {command!r} in the composition table")
    if feature not in features():
        raise KeyError(f"no feature {feature!r} in the composition table")
    return _CELLS.get((command, feature), Cell(APPLIED))


def matrix() -> list[tuple[str, list[tuple[str, Cell]]]]:
    """Every command's row: (command key, [(feature key, cell) for every feature])."""
    return [(c, [(f, cell(c, f)) for f in features()]) for c in COMMANDS]


def conflicts() -> dict[frozenset[str], str]:
    """The pairs of features that never combine, with the reason."""
    return dict(_CONFLICTS)


def check(command: str, present: Iterable[str], *, path: str | None = None,
          fields: dict[str, str] | None = None) -> None:
    """Refuse, in one line naming the command and the feature, the first feature of
    ``present`` that ``command`` does not apply, or the first pair of them that conflicts.

    ``fields`` overrides a feature's field in the message (``--network`` for a network file).
    """
    present = tuple(present)
    table = features()
    fields = fields or {}
    for f in present:
        c = cell(command, f)
        if c.kind == REFUSED:
            label, fld = table[f]
            raise SpecError(f"{COMMANDS[command]} does not combine with {label}: {c.note}", path=path,
                            field=fields.get(f, fld))
    for pair, why in _CONFLICTS.items():
        if pair <= set(present):
            f = sorted(pair)[0]
            raise SpecError(f"{COMMANDS[command]}: {' and '.join(table[p][0] for p in sorted(pair))}: {why}",
                            path=path, field=fields.get(f, table[f][1]))


def trivial_network(net) -> bool:
    """No delay, no loss, no send period, no own clock: the synchronous run whatever Ts is."""
    return (all(e.delay.zero and e.loss.zero and e.period is None and e.trigger is None for e in net.edges)
            and all(c.sample_period is None and c.offset == 0.0 for c in net.clocks))


def design_features(design, *, network=None, sample_period: float | None = None, precision: str = "double",
                    noise: bool = False, mcap: bool = False, ros2: bool = False) -> tuple[str, ...]:
    """The features a run of ``design`` has: its law family, its leader mode, ``u_max``, the
    network (``network``, a parsed model that replaces the spec's, else the spec's own, when it
    is not the synchronous run itself), measurement noise, the precision and ``--mcap``."""
    out = [f"law:{design.law}", "leader-input" if design.leader_input else "leader-expression"]
    if design.u_max is not None:
        out.append("u_max")
    net = network if network is not None else (design.simulation.network if design.simulation is not None
                                               else None)
    if net is not None and net.triggered:       # the trigger is a feature of its own; the rest is "network"
        out.append("trigger")
        net = replace(net, edges=tuple(replace(e, trigger=None) for e in net.edges))
    if net is not None and not (net.is_ideal(float(sample_period)) if sample_period is not None
                                else trivial_network(net)):
        out.append("network")
    if noise:
        out.append("noise")
    if precision in ("double", "float"):        # another value is refused by the command's own check
        out.append(precision)
    if mcap:
        out.append("mcap")
    if ros2:
        out.append("ros2")
    return tuple(out)


def require(command: str, design, *, network=None, network_field: str | None = None,
            sample_period: float | None = None, precision: str = "double", noise: bool = False,
            mcap: bool = False, ros2: bool = False) -> None:
    """:func:`check` the features of ``design`` (and of the command's options) for ``command``."""
    present = design_features(design, network=network, sample_period=sample_period, precision=precision,
                              noise=noise, mcap=mcap, ros2=ros2)
    check(command, present, path=design.source,
          fields={"network": network_field, "trigger": network_field} if network_field is not None else None)


def network_summary(design) -> str | None:
    """The words of the spec's own network for every period (None: none, or an ideal one)."""
    net = design.simulation.network if design.simulation is not None else None
    if net is None or trivial_network(net):
        return None
    return network_words(net, None, tuple(a.name for a in design.agents))


def network_words(net, Ts: float | None, names: tuple[str, ...]) -> str:
    """The network of a run in a few words, for its console line: the delays, the losses,
    the send periods and the agents' own clocks, and the seed (``Ts`` None: of every period)."""
    parts = []
    fixed = sorted({e.delay.fixed for e in net.edges})
    rand = sorted({(e.delay.random, e.delay.distribution) for e in net.edges if e.delay.random > 0})
    if any(v > 0 for v in fixed) or rand:
        d = _span([v for v in fixed], "s")
        if rand:
            d += " + " + ", ".join(f"{r:g} s {dist}" for r, dist in rand)
        parts.append(f"delay {d}")
    losses = [e.loss for e in net.edges if not e.loss.zero]
    if losses:
        iid = sorted({lo.p for lo in losses if not lo.gilbert_elliott})
        ge = sum(1 for lo in losses if lo.gilbert_elliott)
        words = []
        if iid:
            words.append(_span(iid, "", pct=True))
        if ge:
            words.append(f"Gilbert-Elliott bursts on {ge} edge{'s' if ge != 1 else ''}")
        parts.append("loss " + ", ".join(words))
    periods = sorted({e.period for e in net.edges
                      if e.period is not None and (Ts is None or net.send_every(e, Ts) > 1)})
    if periods:
        parts.append(f"send period {_span(periods, 's')}")
    own = [names[i] for i, c in enumerate(net.clocks)
           if (c.sample_period is not None and (Ts is None or c.sample_period != Ts)) or c.offset != 0.0]
    if own:
        parts.append(f"own clocks: {', '.join(own[:4])}{' ...' if len(own) > 4 else ''}")
    if any(e.reorder for e in net.edges):
        parts.append("reordering")
    rules = sorted({e.trigger.words() for e in net.edges if e.trigger is not None})
    if rules:
        parts.append(", ".join(rules[:2]) + (" ..." if len(rules) > 2 else ""))
    parts.append(f"seed {net.seed}")
    return ", ".join(parts)


def _span(values: list[float], unit: str, pct: bool = False) -> str:
    def one(v: float) -> str:
        return f"{v:.3g}" + (" " + unit if unit else "") if not pct else f"{v * 100:.3g} %"
    lo, hi = min(values), max(values)
    return one(hi) if lo == hi else f"{one(lo)} .. {one(hi)}"
