"""The sub-parsers of the ``synth`` command line, one builder per command (see synth.cli)."""

from __future__ import annotations

import argparse
import difflib
from pathlib import Path
from typing import NoReturn

from synth.starter_limits import RING_MIN_AGENTS, STARTER_MAX_ORDER, TOPOLOGIES


class Parser(argparse.ArgumentParser):
    """argparse with synth's refusal: one line and exit 2. argparse's own printed the usage block
    above the error, several lines for a mistyped option value."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message}; see `{self.prog} --help`\n")


def did_you_mean(word: str, known: list[str]) -> str:
    """" (did you mean 'X'?)" for the known word closest to ``word``, or "" (difflib's ratio >= 0.6)."""
    close = difflib.get_close_matches(word, known, n=1)
    return f" (did you mean '{close[0]}'?)" if close else ""


def option_strings(parser: argparse.ArgumentParser) -> list[str]:
    """The long options ``parser`` takes (``--plant``, ...)."""
    return [o for a in parser._actions for o in a.option_strings if o.startswith("--")]


def unknown_options(parser: argparse.ArgumentParser, extra: list[str]) -> str:
    """argparse's "unrecognized arguments" message with a suggestion for the first mistyped option."""
    first = next((a for a in extra if a.startswith("--")), None)
    hint = did_you_mean(first.split("=", 1)[0], option_strings(parser)) if first is not None else ""
    return f"unrecognized arguments: {' '.join(extra)}{hint}"


def _plant_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--plant", required=True, metavar="SPEC.yaml", help="plant spec file")
    p.add_argument("--order", type=int, default=None, metavar="N",
                   help="system order n (default: the spec's own; required when the spec leaves it open)")
    p.add_argument("--allow-large", action="store_true",
                   help="derive even when the law is predicted past the size budget (see synth.law.budget)")


def _campaign_args(sub) -> None:
    c = sub.add_parser("campaign", help="Monte-Carlo robustness and design sweeps (locally or on Dask)")
    c.add_argument("report", nargs="*", metavar="report DIR",
                   help="re-draw summary.json and the figures of a campaign folder from its store")
    c.add_argument("--plant", default=None, metavar="SPEC.yaml",
                   help="plant spec file (required, no default, except for 'report')")
    c.add_argument("--order", type=int, default=None, metavar="N", help="system order n (default: the spec's)")
    c.add_argument("--config", type=Path, default=None, metavar="campaign.yaml",
                   help="the study (required, no default, except for 'report'; see README)")
    c.add_argument("--out", type=Path, default=None, help="campaign folder (default results/campaign_<name>)")
    where = c.add_mutually_exclusive_group()
    where.add_argument("--scheduler", default=None, metavar="ADDRESS",
                       help="run on this Dask distributed scheduler (tcp://HOST:PORT) (default: a local pool)")
    where.add_argument("--workers", type=int, default=None, metavar="N",
                       help="local worker processes (default: the number of cores)")
    c.add_argument("--resume", action="store_true", help="continue the campaign stored in --out")
    c.add_argument("--quiet", action="store_true", help="no progress bar")
    c.add_argument("--samples", type=int, default=None, metavar="N",
                   help="override the file's sample count (default: the file's samples)")
    c.add_argument("--allow-large", action="store_true", help=argparse.SUPPRESS)


def _add_generate(sub) -> None:
    g = sub.add_parser("generate", help="generate C and a Python wrapper (the default command)")
    _plant_args(g)
    g.add_argument("--out", type=Path, default=None, help="output folder (default generated/<plant name>)")
    g.add_argument("--precision", choices=("double", "float"), default="double",
                   help="floating-point type of the generated C, double or float (default: double)")
    g.add_argument("--force", action="store_true",
                   help="overwrite synth's own files that were edited (foreign files are always refused)")
    g.add_argument("--sample-period-result", type=Path, default=None, metavar="FILE",
                   help="record the JSON of `synth sample-period --json` (this spec and precision) in "
                        "manifest.json and the header (default: none recorded)")
    g.add_argument("--node", choices=("dds",), default=None,
                   help="also write a node program per agent over Eclipse Cyclone DDS, built by `make nodes` "
                        "(default: none)")
    _add_ros2(g)
    g.add_argument("--proof", choices=("eva",), default=None,
                   help="also write a Frama-C Eva harness per agent over the spec's proof: box and `make prove`, "
                        "which proves step() free of run-time errors there (default: none; docs/reliability.md)")
    g.add_argument("--fmu", action="store_true",
                   help="also write a co-simulation FMU per agent, <P>_<agent>.fmu, for x86_64-linux "
                        "(default: none; docs/integration.md)")
    g.add_argument("--fmi", type=int, default=None, metavar="3|2",
                   help="the FMI version of --fmu's FMUs (default: 3)")
    g.add_argument("--sample-period", type=float, default=None, metavar="Ts",
                   help="the FMUs' fixed step, the controllers' period (default: the safe period of "
                        "--sample-period-result; with neither, each doStep(h) of the master is one sample "
                        "of Ts = h)")


def _add_ros2(p) -> None:
    p.add_argument("--ros2", action="store_true",
                   help="the DDS nodes speak as ROS 2 nodes over rmw_cyclonedds: topics /<namespace>/<agent>/state "
                        "and .../plant, type <name>_msgs/msg/Sample, whose package is written beside (with --node "
                        "dds; docs/network.md)")
    p.add_argument("--ros2-namespace", default=None, metavar="NS",
                   help="the ROS 2 namespace of --ros2 (default: the plant's name)")


def _add_deploy_test(sub) -> None:
    d = sub.add_parser("deploy-test", help="run the agents as processes over Cyclone DDS on loopback and "
                                          "compare them with the host's sampled run")
    _plant_args(d)
    d.add_argument("--case", required=True, metavar="C", help="the simulation case")
    d.add_argument("--sample-period", type=float, required=True, metavar="Ts", help="every agent's period")
    d.add_argument("--horizon", type=float, required=True, metavar="T", help="seconds of virtual time")
    d.add_argument("--out", type=Path, default=None, help="folder for summary.json and the processes' logs "
                                                          "(default: none written)")
    _add_ros2(d)
    d.add_argument("--free-run", action="store_true",
                   help="run on the wall clock with best-effort delivery and report the measured delays")
    d.add_argument("--timeout", type=float, default=60.0, metavar="S",
                   help="seconds any one wait of a process may take (default: 60)")
    d.add_argument("--mcap", action="store_true",
                   help="also write what the nodes and the plant process logged as <case>.mcap in --out, one "
                        "channel per agent and signal, for Foxglove and PlotJuggler (needs the mcap package; "
                        "default: none)")


def _add_fmu_test(sub) -> None:
    f = sub.add_parser("fmu-test", help="run the closed loop with every agent as its FMU under fmpy and compare "
                                        "it with the host's sampled run")
    _plant_args(f)
    f.add_argument("--case", required=True, metavar="C", help="the simulation case")
    f.add_argument("--sample-period", type=float, required=True, metavar="Ts", help="every agent's period")
    f.add_argument("--horizon", type=float, required=True, metavar="T", help="seconds of simulated time")
    f.add_argument("--fmi", type=int, default=3, metavar="3|2", help="the FMI version of the FMUs (default: 3)")
    f.add_argument("--out", type=Path, required=True, metavar="DIR",
                   help="folder for summary.json and the FMUs it ran")
    f.add_argument("--mcap", action="store_true",
                   help="also write what the FMUs and the plants did as <case>.mcap in --out, one channel per "
                        "agent and signal, for Foxglove and PlotJuggler (needs the mcap package; default: none)")


def _add_report(sub) -> None:
    r = sub.add_parser("report", help="write a Markdown report of the derived law")
    _plant_args(r)
    r.add_argument("--out", type=Path, default=None, help="report file (default <plant name>_report.md)")
    r.add_argument("--force", action="store_true", help="overwrite an existing file that is not a synth report")


def _add_eval(sub) -> None:
    e = sub.add_parser("eval", help="evaluate one agent's law at a point; prints JSON",
                       epilog="The point file (its format: docs/cli.md, the paragraph on `synth eval`): "
                              '{"t": 0.3, "x": [...], "yhat": [...], "neighbors": {"3": [...]}, "theta_hat": [...], '
                              '"chi": 0.2}.')
    _plant_args(e)
    e.add_argument("--agent", required=True, metavar="NAME|I", help="the agent: its name or its 1-based number")
    e.add_argument("--at", required=True, metavar="POINT.json",
                   help="the point: a JSON file of t, x, yhat, neighbors, theta_hat, chi (format: docs/cli.md)")
    e.add_argument("--backend", choices=("casadi", "sympy", "c"), default="casadi",
                   help="what evaluates the law: casadi (synth's derivation), sympy (an independent "
                        "derivation, n <= 3) or c (the generated C) (default: casadi)")


def _add_simulate(sub) -> None:
    s = sub.add_parser("simulate", help="simulate the closed loop through the generated C")
    _plant_args(s)
    s.add_argument("--case", default="all", metavar="NAME|all",
                   help="the case of the spec's simulation: section to run, or all (default: all)")
    s.add_argument("--out", type=Path, default=None, help="results folder (default results/<plant name>)")
    # The defaults quoted here are simulate()'s; tests/test_cli_help.py keeps them in step.
    s.add_argument("--rtol", type=float, default=None,
                   help="relative tolerance of the integrator (default: 1e-08 for cvode, 1e-06 for radau)")
    s.add_argument("--atol", type=float, default=None,
                   help="absolute tolerance of the integrator (default: 1e-10 for cvode, 1e-08 for radau)")
    s.add_argument("--quiet", action="store_true", help="no progress bar")
    s.add_argument("--no-figures", action="store_true",
                   help="write the trajectories and summary.json but no figures (faster)")
    s.add_argument("--sample-period", type=float, default=None, metavar="Ts",
                   help="run the controllers through the generated step() at period Ts "
                        "(default: continuous-time controllers)")
    s.add_argument("--integrator", choices=("auto", "cvode", "radau"), default="auto",
                   help="the continuous-time integrator: cvode (SUNDIALS' CVODE compiled with the generated "
                        "C; docs/simulation-speed.md), radau (scipy's, stepped from Python), or auto: cvode "
                        "where it can run the case and SUNDIALS is installed, else radau (default: auto)")
    s.add_argument("--max-steps", type=int, default=None, metavar="N",
                   help="cap on the solver's steps per case (default 50000); past it the run stops")
    s.add_argument("--horizon", type=float, default=None, metavar="T",
                   help="simulated time in seconds, overriding the spec's simulation.horizon "
                        "(default: the spec's, 20 when it gives none)")
    s.add_argument("--network", type=Path, default=None, metavar="FILE",
                   help="a YAML file of the network between the agents (delay, loss, periods, clocks) for a "
                        "sampled run; it replaces simulation.network (default: the spec's, else none)")
    s.add_argument("--mcap", action="store_true",
                   help="also write each case's record (the NPZ's arrays) as <case>.mcap in --out, one channel per "
                        "agent and signal, for Foxglove and PlotJuggler (needs the mcap package; default: none)")


def _add_bounds(sub) -> None:
    b = sub.add_parser("bounds", help="print the guaranteed bounds of Proposition 1")
    _plant_args(b)


def _add_pil(sub) -> None:
    pl = sub.add_parser("pil", help="processor-in-the-loop: the agents' step() on an emulated Cortex-M4 (QEMU)")
    _plant_args(pl)
    pl.add_argument("--case", default="all", metavar="C|all", help="the simulation case, or all (default: all)")
    pl.add_argument("--sample-period", type=float, required=True, metavar="Ts", help="the controllers' period")
    pl.add_argument("--precision", choices=("float", "double"), default="float",
                    help="the generated package's real type (default: float)")
    pl.add_argument("--agents", default="all", metavar="all|NAME,...",
                    help="the agents that run on the target, by name or 1-based number (e.g. agent1,3); the rest "
                         "run on the host (default: all)")
    pl.add_argument("--horizon", type=float, default=None, metavar="T",
                    help="simulated time (default: the spec's simulation.horizon)")
    pl.add_argument("--out", type=Path, default=None, help="results folder (default results/<plant name>_pil)")
    pl.add_argument("--quiet", action="store_true", help="no progress bar")
    pl.add_argument("--sample-period-result", type=Path, default=None, metavar="FILE",
                    help="the JSON of `synth sample-period --json` for this spec and precision: warn when Ts is "
                         "more than twice the safe period it recorded (default: no check)")
    pl.add_argument("--mcap", action="store_true",
                    help="also write each case's record of the PIL run as <case>.mcap in --out, one channel per "
                         "agent and signal, for Foxglove and PlotJuggler (needs the mcap package; default: none)")


def _add_init(sub) -> None:
    i = sub.add_parser("init", help="write a commented starter spec NAME.yaml in the current folder")
    i.add_argument("name", metavar="NAME", help="plant name (a C identifier) and file stem")
    i.add_argument("--agents", type=int, default=3, metavar="N", help="number of agents (default: 3)")
    i.add_argument("--order", type=int, default=2, metavar="n",
                   help=f"system order n of every agent, 1 .. {STARTER_MAX_ORDER} (default: 2)")
    i.add_argument("--topology", choices=TOPOLOGIES, default="chain",
                   help=f"communication graph; agent 1 hears the leader; a ring needs at least {RING_MIN_AGENTS} "
                        "agents (default: chain)")
    i.add_argument("--force", action="store_true", help="replace an existing NAME.yaml")


def _add_schema(sub) -> None:
    sub.add_parser("schema", help="print the JSON Schema of a spec (for editors' completion)")


def _add_sample_period(sub) -> None:
    sp = sub.add_parser("sample-period", help="find the largest sample period that keeps every funnel")
    _plant_args(sp)
    sp.add_argument("--case", default="all", metavar="NAME|all", help="the case to keep, or all (default: all)")
    sp.add_argument("--precision", choices=("double", "float"), default="double",
                    help="floating-point type of the generated C (default: double)")
    sp.add_argument("--json", action="store_true", help="print one JSON object")
    sp.add_argument("--quiet", action="store_true", help="no progress bar")
    sp.add_argument("--max-simulations", type=int, default=60, metavar="N",
                    help="cap on the simulations (one case at one period each; default 60)")
    sp.add_argument("--min-period", type=float, default=None, metavar="Ts",
                    help="smallest period tried (default: horizon / 2e6 samples, at least 1e-6 s)")
    sp.add_argument("--horizon", type=float, default=None, metavar="T",
                    help="simulated time (default: the spec's simulation.horizon)")
    sp.add_argument("--time-budget", type=float, default=None, metavar="S",
                    help="refuse a simulation estimated longer than S seconds (default: warn past 60 s)")


def _add_compare(sub) -> None:
    c = sub.add_parser("compare", help="simulate one plant under several tracking laws and tabulate them "
                                       "(compare.json, compare.md, overlays)")
    c.add_argument("specs", nargs="+", metavar="SPEC", help="spec files alike in all but law: and the agents' gain:")
    c.add_argument("--case", default="all", metavar="C|all", help="the simulation case, or all (default: all)")
    c.add_argument("--out", type=Path, default=None, help="results folder (default results/compare)")
    c.add_argument("--order", type=int, default=None, metavar="N",
                   help="system order n (default: the specs' own; required when they leave it open)")
    c.add_argument("--horizon", type=float, default=None, metavar="T",
                   help="simulated time in seconds (default: the specs' simulation.horizon)")
    c.add_argument("--sample-period-search", action="store_true",
                   help="also find each law's largest safe sample period (slow: a search per law and case)")
    c.add_argument("--host-only", action="store_true",
                   help="skip the Cortex-M4 figures (.text bytes, instructions per step under QEMU)")
    c.add_argument("--quiet", action="store_true", help="no progress bars")
    c.add_argument("--allow-large", action="store_true",
                   help="derive even when a law is predicted past the size budget (see synth.law.budget)")
    c.add_argument("--tune", action="store_true",
                   help="tune every law with synth tune first (the same --trials each) and compare the tuned designs")
    c.add_argument("--trials", type=int, default=None, metavar="N",
                   help="with --tune: trials per law (default: the --tune-config's, else 40)")
    c.add_argument("--tune-config", type=Path, default=None, metavar="TUNE.yaml",
                   help="with --tune: the search every law gets (default: each law's own gains; see docs/tune.md)")
    c.add_argument("--workers", type=int, default=None, metavar="K",
                   help="with --tune: local worker processes (default: the number of cores)")


def _add_tune(sub) -> None:
    t = sub.add_parser("tune", help="search the design gains for a law that holds every funnel within the limits "
                                    "(tuned.yaml, tune.json, tune.md)")
    _plant_args(t)
    t.add_argument("--case", default=None, metavar="C|all",
                   help="the case to hold, or all (default: the config's cases, else all)")
    t.add_argument("--config", type=Path, default=None, metavar="TUNE.yaml",
                   help="what to tune, in which ranges, and the objective (default: every gain, a decade either "
                        "side; see docs/tune.md)")
    t.add_argument("--trials", type=int, default=None, metavar="N",
                   help="trials, the spec's own gains first (default: the config's, else 40)")
    where = t.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, default=None, metavar="K",
                       help="local worker processes (default: the number of cores)")
    where.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT",
                       help="run the trials on this Dask distributed scheduler (default: a local pool)")
    t.add_argument("--seed", type=int, default=None, metavar="S",
                   help="the sampler's seed (default: the config's, else 0)")
    t.add_argument("--horizon", type=float, default=None, metavar="T",
                   help="simulated time in seconds (default: the config's, else the spec's)")
    t.add_argument("--out", type=Path, required=True, metavar="DIR",
                   help="folder for tuned.yaml, tune.json, tune.md and convergence.png")
    t.add_argument("--quiet", action="store_true", help="no progress bar")


def add_commands(sub) -> None:
    """Add every command's sub-parser to ``sub`` (from ``add_subparsers``), in help order."""
    _add_generate(sub)
    _add_report(sub)
    _add_eval(sub)
    _add_simulate(sub)
    _add_bounds(sub)
    _add_sample_period(sub)
    _add_pil(sub)
    _add_init(sub)
    _add_schema(sub)
    _campaign_args(sub)
    _add_deploy_test(sub)
    _add_compare(sub)
    _add_tune(sub)
    _add_fmu_test(sub)
