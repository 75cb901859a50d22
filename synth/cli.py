"""The ``synth`` command line: a thin layer over the library.

    synth [--order N] --plant P [--out DIR] [--precision double|float] [--force]
          [--sample-period-result FILE] [--node dds]
    synth report   --plant P [--order N] [--out FILE] [--force]
    synth eval     --plant P [--order N] --agent NAME|I --at POINT.json [--backend casadi|sympy|c]
    synth simulate --plant P [--case NAME|all] [--order N] [--out DIR] [--rtol R --atol A]
                   [--quiet] [--sample-period Ts] [--max-steps N] [--horizon T] [--network FILE]
    synth bounds   --plant P [--order N]
    synth pil      --plant P [--case C|all] --sample-period Ts [--precision float|double]
                   [--agents all|NAME,...] [--horizon T] [--out DIR] [--quiet]
    synth init     NAME [--agents N] [--order n] [--topology chain|star|ring] [--force]
    synth schema
    synth sample-period --plant P [--case NAME|all] [--precision float] [--json] [--quiet]
                   [--max-simulations N] [--min-period Ts] [--horizon T] [--time-budget S]
    synth campaign --plant P --config campaign.yaml [--out DIR] [--scheduler ADDRESS | --workers N]
                   [--resume] [--quiet] [--samples N]
    synth campaign report DIR
    synth deploy-test --plant P --case C --sample-period Ts --horizon T [--out DIR] [--free-run]
                   [--timeout S]

Every :class:`synth.errors.SynthError` becomes a one-line message on stderr and exit code 2.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
from collections.abc import Callable, Sequence
from pathlib import Path

from synth import interrupt
from synth.errors import OutputError, SynthError
from synth.spec.starter import RING_MIN_AGENTS, STARTER_MAX_ORDER, TOPOLOGIES
from synth.version import __version__
from synth.words import plural

COMMANDS = ("generate", "report", "eval", "simulate", "bounds", "sample-period", "pil", "init", "schema",
            "campaign", "deploy-test")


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


def _add_deploy_test(sub) -> None:
    d = sub.add_parser("deploy-test", help="run the agents as processes over Cyclone DDS on loopback and "
                                          "compare them with the host's sampled run")
    _plant_args(d)
    d.add_argument("--case", required=True, metavar="C", help="the simulation case")
    d.add_argument("--sample-period", type=float, required=True, metavar="Ts", help="every agent's period")
    d.add_argument("--horizon", type=float, required=True, metavar="T", help="seconds of virtual time")
    d.add_argument("--out", type=Path, default=None, help="folder for summary.json and the processes' logs "
                                                          "(default: none written)")
    d.add_argument("--free-run", action="store_true",
                   help="run on the wall clock with best-effort delivery and report the measured delays")
    d.add_argument("--timeout", type=float, default=60.0, metavar="S",
                   help="seconds any one wait of a process may take (default: 60)")


def _add_report(sub) -> None:
    r = sub.add_parser("report", help="write a Markdown report of the derived law")
    _plant_args(r)
    r.add_argument("--out", type=Path, default=None, help="report file (default <plant name>_report.md)")
    r.add_argument("--force", action="store_true", help="overwrite an existing file that is not a synth report")


def _add_eval(sub) -> None:
    e = sub.add_parser("eval", help="evaluate one agent's law at a point; prints JSON")
    _plant_args(e)
    e.add_argument("--agent", required=True, metavar="NAME|I", help="the agent: its name or its 1-based number")
    e.add_argument("--at", required=True, metavar="POINT.json", help="the point (see README)")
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
                   help="relative tolerance of the integrator (default: 1e-06)")
    s.add_argument("--atol", type=float, default=None,
                   help="absolute tolerance of the integrator (default: 1e-08)")
    s.add_argument("--quiet", action="store_true", help="no progress bar")
    s.add_argument("--no-figures", action="store_true",
                   help="write the trajectories and summary.json but no figures (faster)")
    s.add_argument("--sample-period", type=float, default=None, metavar="Ts",
                   help="run the controllers through the generated step() at period Ts "
                        "(default: continuous-time controllers)")
    s.add_argument("--max-steps", type=int, default=None, metavar="N",
                   help="cap on the solver's steps per case (default 50000); past it the run stops")
    s.add_argument("--horizon", type=float, default=None, metavar="T",
                   help="simulated time in seconds, overriding the spec's simulation.horizon "
                        "(default: the spec's, 20 when it gives none)")
    s.add_argument("--network", type=Path, default=None, metavar="FILE",
                   help="a YAML file of the network between the agents (delay, loss, periods, clocks) for a "
                        "sampled run; it replaces simulation.network (default: the spec's, else none)")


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


def _parser() -> argparse.ArgumentParser:
    usage = __doc__.split("\n\n")[1]
    top = argparse.ArgumentParser(prog="synth", formatter_class=argparse.RawDescriptionHelpFormatter,
                                  description="Derive, generate and simulate distributed adaptive "
                                              "prescribed-performance controllers.",
                                  epilog="commands:\n" + usage + "\n\nErrors in a spec exit with code 2.")
    top.add_argument("--version", action="version", version=f"synth {__version__}")
    sub = top.add_subparsers(dest="command", metavar="COMMAND")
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
    return top


def _load(args: argparse.Namespace):
    from synth.spec.model import load_spec
    return load_spec(args.plant)


def _generate(args: argparse.Namespace) -> int:
    from synth.emit import generate
    result = generate(args.plant, order=args.order, out=args.out, precision=args.precision, force=args.force,
                      sample_period_result=args.sample_period_result, node=args.node)
    print(f"wrote {plural(len(result.files), 'file')} to {result.out_dir}")
    return 0


def _report(args: argparse.Namespace) -> int:
    from synth.analysis import write_report
    design = _load(args).at_order(args.order)
    out = args.out or Path(f"{design.name}_report.md")
    write_report(design, out, force=args.force)
    print(f"wrote {out}")
    return 0


def _eval(args: argparse.Namespace) -> int:
    from synth.evaluate import evaluate
    record = evaluate(_load(args), args.agent, args.at, order=args.order, backend=args.backend)
    print(json.dumps(record))
    return 0


def _simulate(args: argparse.Namespace) -> int:
    from synth.simulate import simulate
    from synth.simulate.results import format_result
    tol = {k: v for k, v in (("rtol", args.rtol), ("atol", args.atol), ("max_steps", args.max_steps),
                             ("horizon", args.horizon), ("network", args.network)) if v is not None}
    spec = _load(args)
    out = args.out if args.out is not None else Path("results") / spec.name
    result = simulate(spec, case=args.case, order=args.order, out=out, quiet=args.quiet,
                      sample_period=args.sample_period, figures=not args.no_figures,
                      on_warning=lambda m: print(f"synth: warning: {m}", file=sys.stderr, flush=True), **tol)
    print(format_result(result))
    for line in result.messages():
        print(f"synth: {line}", file=sys.stderr)
    return result.exit_status


def _bounds(args: argparse.Namespace) -> int:
    from synth.analysis import format_bounds, guaranteed_bounds
    print(format_bounds(guaranteed_bounds(_load(args).at_order(args.order))))
    return 0


def _pil(args: argparse.Namespace) -> int:
    from synth.pil import pil
    from synth.pil.report import format_pil
    spec = _load(args)
    out = args.out if args.out is not None else Path("results") / f"{spec.name}_pil"
    result = pil(spec, args.sample_period, case=args.case, order=args.order, precision=args.precision,
                 agents=args.agents, horizon=args.horizon, out=out, quiet=args.quiet)
    print(format_pil(result))
    for line in result.pil.messages():
        print(f"synth: {line}", file=sys.stderr)
    return result.pil.exit_status


def _init(args: argparse.Namespace) -> int:
    from synth.spec.starter import starter_summary, write_starter
    try:
        here = Path.cwd()
    except OSError as exc:          # the current folder was removed
        raise OutputError(f"cannot find the current folder ({exc.strerror}); cd into a folder and run "
                          "synth init again") from None
    path = write_starter(args.name, here, agents=args.agents, order=args.order, topology=args.topology,
                         force=args.force)
    print(f"wrote {path.name} ({starter_summary(args.agents, args.order, args.topology)}); run "
          f"`synth simulate --plant {path.name}`")
    return 0


def _schema(args: argparse.Namespace) -> int:
    from synth.spec.schema import spec_schema
    print(json.dumps(spec_schema(), indent=2, sort_keys=True))
    return 0


def _progress_line(line: str) -> None:
    """A line from a running search, on stderr above its progress bars."""
    from tqdm import tqdm
    tqdm.write(f"synth: {line}", file=sys.stderr)


def _sample_period(args: argparse.Namespace) -> int:
    from synth.simulate import sample_period
    from synth.simulate.period import format_sample_period
    r = sample_period(_load(args), case=args.case, order=args.order, precision=args.precision,
                      quiet=args.quiet, max_simulations=args.max_simulations, min_period=args.min_period,
                      horizon=args.horizon, time_budget=args.time_budget, report=_progress_line)
    print(json.dumps(r.to_json()) if args.json else format_sample_period(r), end="\n" if args.json else "")
    if r.refusal is not None:
        # The text account already gave the reason on stdout; JSON has it in "refusal" only.
        print("synth: no safe sample period confirmed" + (f": {r.refusal}" if args.json else " (see above)"),
              file=sys.stderr)
    return r.exit_status


def _campaign(args: argparse.Namespace) -> int:
    from synth.campaign import load_config, run_campaign, write_report
    if args.report:
        if len(args.report) != 2 or args.report[0] != "report":
            raise SynthError("use 'synth campaign --plant P --config C' or 'synth campaign report DIR'")
        summary = write_report(Path(args.report[1]))
    else:
        if args.plant is None or args.config is None:
            raise SynthError("synth campaign needs --plant SPEC.yaml and --config campaign.yaml")
        cfg = load_config(args.config)
        out = args.out if args.out is not None else Path("results") / f"campaign_{Path(args.config).stem}"
        run = run_campaign(args.plant, cfg, out, workers=args.workers, scheduler=args.scheduler,
                           resume=args.resume, quiet=args.quiet, samples=args.samples, order=args.order)
        summary = write_report(run.out)
        if run.lost:
            print(f"synth: {plural(run.lost, 'sample')} lost {'its' if run.lost == 1 else 'their'} worker; run again "
                  "with --resume", file=sys.stderr)
    lo, hi = summary["wilson95"]
    rate = summary["hold_rate"]
    print(f"{summary['held']}/{summary['samples']} samples held"
          + (f" ({rate:.1%}, 95% Wilson interval {lo:.1%}..{hi:.1%})" if rate is not None else ""))
    return 0


def _deploy_test(args: argparse.Namespace) -> int:
    from synth.nodes.deploy import deploy_test, format_deploy
    r = deploy_test(args.plant, args.case, args.sample_period, args.horizon, order=args.order, out=args.out,
                    free_run=args.free_run, timeout=args.timeout)
    print(format_deploy(r))
    return 0 if (r.agree or r.free_run) else 1


HANDLERS: dict[str, Callable[[argparse.Namespace], int]] = {
    "generate": _generate, "report": _report, "eval": _eval, "simulate": _simulate, "bounds": _bounds,
    "sample-period": _sample_period, "pil": _pil, "init": _init, "schema": _schema, "campaign": _campaign,
    "deploy-test": _deploy_test,
}


def main(argv: Sequence[str] | None = None) -> int:
    """Run one command; Ctrl-C anywhere in it exits 130 with one line."""
    if threading.current_thread() is not threading.main_thread():
        return _main(argv)
    interrupt.Interrupt.seen = False
    interrupt.arm()
    previous = signal.signal(signal.SIGINT, interrupt.handler)
    hook = sys.unraisablehook
    sys.unraisablehook = lambda u: interrupt.unraisable(hook, u)
    try:
        return _main(argv)
    except BaseException as exc:
        if not interrupt.caused_by_interrupt(exc):
            raise
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        print("synth: interrupted", file=sys.stderr)
        return 130
    finally:
        sys.unraisablehook = hook
        signal.signal(signal.SIGINT, previous)


# Options that take a number. argparse reads "-1e-3" (a negative number in exponent form, or
# -inf) after one of them as an option of its own and says "expected one argument"; joined as
# --opt=-1e-3 the value reaches the command, which says what range it needs.
_NUMERIC = frozenset({"--sample-period", "--min-period", "--horizon", "--rtol", "--atol", "--max-steps",
                      "--max-simulations", "--order", "--agents", "--agent", "--workers", "--samples"})


def _join_negative_numbers(argv: list[str]) -> list[str]:
    out: list[str] = []
    for a in argv:
        if out and out[-1] in _NUMERIC and a.startswith("-"):
            try:
                float(a)
            except ValueError:
                pass
            else:
                out[-1] = f"{out[-1]}={a}"
                continue
        out.append(a)
    return out


def _main(argv: Sequence[str] | None) -> int:
    argv = _join_negative_numbers(list(sys.argv[1:] if argv is None else argv))
    # `synth --order 3 --plant spec.yaml` is the generate command.
    if argv and argv[0] not in COMMANDS and argv[0] not in ("-h", "--help", "--version"):
        argv.insert(0, "generate")
    parser = _parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    from synth.law.budget import allow_large
    try:
        with allow_large(getattr(args, "allow_large", False)):   # init and schema have no --allow-large
            return HANDLERS[args.command](args)
    except SynthError as exc:
        print(f"synth: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
