"""The ``synth`` command line: a thin layer over the library.

    synth [--order N] --plant P [--out DIR] [--precision double|float] [--force]
          [--sample-period-result FILE] [--node dds] [--proof eva]
    synth report   --plant P [--order N] [--out FILE] [--force]
    synth eval     --plant P [--order N] --agent NAME|I --at POINT.json [--backend casadi|sympy|c]
    synth simulate --plant P [--case NAME|all] [--order N] [--out DIR] [--rtol R --atol A]
                   [--quiet] [--sample-period Ts] [--max-steps N] [--horizon T] [--network FILE] [--mcap]
    synth bounds   --plant P [--order N]
    synth pil      --plant P [--case C|all] --sample-period Ts [--precision float|double]
                   [--agents all|NAME,...] [--horizon T] [--out DIR] [--quiet] [--mcap]
    synth init     NAME [--agents N] [--order n] [--topology chain|star|ring] [--force]
    synth schema
    synth sample-period --plant P [--case NAME|all] [--precision float] [--json] [--quiet]
                   [--max-simulations N] [--min-period Ts] [--horizon T] [--time-budget S]
    synth campaign --plant P --config campaign.yaml [--out DIR] [--scheduler ADDRESS | --workers N]
                   [--resume] [--quiet] [--samples N]
    synth campaign report DIR
    synth deploy-test --plant P --case C --sample-period Ts --horizon T [--out DIR] [--free-run]
                   [--timeout S] [--mcap]
    synth compare  SPEC... [--case C|all] [--out DIR] [--sample-period-search] [--horizon T]
                   [--host-only] [--quiet] [--tune [--trials N] [--tune-config TUNE.yaml] [--workers K]]
    synth tune     --plant P [--case C|all] [--config TUNE.yaml] [--trials N]
                   [--workers K | --scheduler tcp://HOST:PORT] [--seed S] [--horizon T] --out DIR

Every :class:`synth.errors.SynthError` becomes a one-line message on stderr and exit code 2.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import threading
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from synth import cli_runs, interrupt
from synth.cli_parsers import Parser, add_commands, did_you_mean, unknown_options
from synth.errors import OutputError, SynthError
from synth.version import __version__
from synth.words import plural

COMMANDS = ("generate", "report", "eval", "simulate", "bounds", "sample-period", "pil", "init", "schema",
            "campaign", "deploy-test", "compare", "tune", "fmu-test")


def _parser() -> argparse.ArgumentParser:
    usage = __doc__.split("\n\n")[1]
    top = Parser(prog="synth", formatter_class=argparse.RawDescriptionHelpFormatter,
                                  description="Derive, generate and simulate distributed adaptive "
                                              "prescribed-performance controllers.",
                                  epilog="commands:\n" + usage + "\n\nErrors in a spec exit with code 2.")
    top.add_argument("--version", action="version", version=f"synth {__version__}")
    sub = top.add_subparsers(dest="command", metavar="COMMAND")
    add_commands(sub)
    return top


def _subparser(parser: argparse.ArgumentParser, command: str | None) -> argparse.ArgumentParser | None:
    """The sub-parser of ``command`` (None for none)."""
    for a in parser._actions:
        if isinstance(a, argparse._SubParsersAction):
            return a.choices.get(command) if command else None
    return None


def _load(args: argparse.Namespace):
    from synth.spec.model import load_spec
    return load_spec(args.plant)


def _design(args: argparse.Namespace, command: str):
    """The spec at its order, with what composes checked for ``command`` (synth.compose)."""
    from synth.compose import require
    design = _load(args).at_order(args.order)
    require(command, design)
    return design


def _generate(args: argparse.Namespace) -> int:
    from synth.emit import generate
    result = generate(args.plant, order=args.order, out=args.out, precision=args.precision, force=args.force,
                      sample_period_result=args.sample_period_result, node=args.node, proof=args.proof,
                      fmu=args.fmu, fmi=args.fmi, sample_period=args.sample_period,
                      ros2=args.ros2 or args.ros2_namespace is not None, ros2_namespace=args.ros2_namespace)
    fmus = result.manifest.get("fmu", {}).get("files", [])
    print(f"wrote {plural(len(result.files), 'file')} to {result.out_dir}"
          + (f" and {plural(len(fmus), 'FMU')} (FMI {result.manifest['fmu']['fmi']}.0)" if fmus else ""))
    return 0


def _report(args: argparse.Namespace) -> int:
    from synth.analysis import write_report
    design = _design(args, "report")
    out = args.out or Path(f"{design.name}_report.md")
    write_report(design, out, force=args.force)
    print(f"wrote {out}")
    return 0


def _eval(args: argparse.Namespace) -> int:
    from synth.evaluate import evaluate
    record = evaluate(_design(args, "eval"), args.agent, args.at, order=args.order, backend=args.backend)
    print(json.dumps(record))
    return 0


INTEGRATORS = {"auto": "auto", "radau": "Radau", "cvode": "CVODE"}    # --integrator: the method it names


def _simulate(args: argparse.Namespace) -> int:
    from synth.simulate import simulate
    from synth.simulate.results import format_result
    tol: dict[str, Any] = {k: v for k, v in (("rtol", args.rtol), ("atol", args.atol), ("max_steps", args.max_steps),
                                             ("horizon", args.horizon), ("network", args.network),
                                             ("method", INTEGRATORS.get(args.integrator or ""))) if v is not None}
    spec = _load(args)
    out = args.out if args.out is not None else Path("results") / spec.name
    result = simulate(spec, case=args.case, order=args.order, out=out, quiet=args.quiet,
                      sample_period=args.sample_period, figures=not args.no_figures, mcap=args.mcap,
                      on_warning=lambda m: print(f"synth: warning: {m}", file=sys.stderr, flush=True), **tol)
    print(format_result(result))
    for line in result.messages():
        print(f"synth: {line}", file=sys.stderr)
    return result.exit_status


def _bounds(args: argparse.Namespace) -> int:
    from synth.analysis import format_bounds, guaranteed_bounds
    print(format_bounds(guaranteed_bounds(_design(args, "bounds"))))
    return 0


def _pil(args: argparse.Namespace) -> int:
    from synth.pil import pil
    from synth.pil.report import format_pil
    spec = _load(args)
    if args.sample_period_result is not None:
        from synth.emit.period_record import load_sample_period_record
        from synth.simulate.setup_warnings import pil_period_warning
        record = load_sample_period_record(args.sample_period_result, spec.at_order(args.order), args.precision)
        warning = pil_period_warning(args.sample_period, record, str(args.sample_period_result))
        if warning is not None:
            print(f"synth: warning: {warning}", file=sys.stderr, flush=True)
    out = args.out if args.out is not None else Path("results") / f"{spec.name}_pil"
    result = pil(spec, args.sample_period, case=args.case, order=args.order, precision=args.precision,
                 agents=args.agents, horizon=args.horizon, out=out, quiet=args.quiet, mcap=args.mcap)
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
    from synth.compose import network_summary
    from synth.simulate import sample_period
    from synth.simulate.period import format_sample_period
    spec = _load(args)
    r = sample_period(spec, case=args.case, order=args.order, precision=args.precision,
                      quiet=args.quiet, max_simulations=args.max_simulations, min_period=args.min_period,
                      horizon=args.horizon, time_budget=args.time_budget, report=_progress_line)
    print(json.dumps(r.to_json()) if args.json else format_sample_period(r), end="\n" if args.json else "")
    words = None if args.json else network_summary(spec.at_order(args.order))
    if words is not None:
        print(f"networked: {words} (every simulation of the search)")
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
    errors = summary.get("errors", 0)
    print(f"{summary['held']}/{summary['samples'] - errors} samples held"
          + (f" ({rate:.1%}, 95% Wilson interval {lo:.1%}..{hi:.1%})" if rate is not None else "")
          + (f"; {plural(errors, 'sample')} could not run (errors, not counted)" if errors else ""))
    if errors:
        first = (summary.get("error_messages") or ["?"])[0]
        print(f"synth: {plural(errors, 'sample')} of the campaign could not run: {first}", file=sys.stderr)
        return 1
    return 0


def _compare(args: argparse.Namespace) -> int:
    from synth.compare import compare, stopped, table
    out = args.out if args.out is not None else Path("results") / "compare"
    if not args.tune and (args.trials is not None or args.tune_config is not None or args.workers is not None):
        raise SynthError("--trials, --tune-config and --workers are options of --tune; add --tune or drop them")
    options = dict(case=args.case, out=out, order=args.order, horizon=args.horizon,
                   sample_period_search=args.sample_period_search, on_target=not args.host_only, quiet=args.quiet,
                   report=None if args.quiet else _progress_line)
    if args.tune:
        from synth.tune.compare import compare_tuned
        r = compare_tuned(args.specs, trials=args.trials, config=args.tune_config, workers=args.workers, **options)
    else:
        r = compare(args.specs, **options)
    print("\n".join(table(r.doc)))
    for line in stopped(r.doc):
        print(f"synth: stopped early: {line[2:]}", file=sys.stderr)
    print(f"results in {out} (compare.md has the definitions)")
    return 0


HANDLERS: dict[str, Callable[[argparse.Namespace], int]] = {
    "generate": _generate, "report": _report, "eval": _eval, "simulate": _simulate, "bounds": _bounds,
    "sample-period": _sample_period, "pil": _pil, "init": _init, "schema": _schema, "campaign": _campaign,
    "deploy-test": cli_runs.deploy_test, "compare": _compare, "tune": cli_runs.tune,
    "fmu-test": cli_runs.fmu_test,
}


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """A warning raised while a command runs, as synth's one line (a library's too: the user
    wants what happened, not Python's file, line and source of the ``warnings.warn`` call)."""
    print(f"synth: warning: {message}", file=sys.stderr if file is None else file, flush=True)


def main(argv: Sequence[str] | None = None) -> int:
    """Run one command; Ctrl-C anywhere in it exits 130 with one line, SIGTERM 143."""
    if threading.current_thread() is not threading.main_thread():
        return _main(argv)
    interrupt.Interrupt.seen = False
    interrupt.Interrupt.signum, interrupt.Interrupt.deferred = signal.SIGINT, None
    interrupt.arm()
    previous = signal.signal(signal.SIGINT, interrupt.handler)
    # SIGTERM (what timeout, CI and systemd send) unwinds like Ctrl-C: without it Python dies at
    # once, and the processes and temporary folders a command made stay behind.
    previous_term = signal.signal(signal.SIGTERM, interrupt.handler)
    hook = sys.unraisablehook
    sys.unraisablehook = lambda u: interrupt.unraisable(hook, u)
    shown = warnings.showwarning
    warnings.showwarning = _show_warning
    try:
        return _main(argv)
    except BrokenPipeError:
        return _pipe_closed()
    except BaseException as exc:
        if not interrupt.caused_by_interrupt(exc):
            raise
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        term = interrupt.Interrupt.signum == signal.SIGTERM
        print("synth: terminated (SIGTERM)" if term else "synth: interrupted", file=sys.stderr)
        return 128 + int(interrupt.Interrupt.signum)
    finally:
        sys.unraisablehook = hook
        warnings.showwarning = shown
        signal.signal(signal.SIGINT, previous)
        signal.signal(signal.SIGTERM, previous_term)


# The exit status of a command whose reader went away (`synth bounds | head -1`): a shell's for a
# process ended by SIGPIPE, 128 + 13.
PIPE_CLOSED = 141


def _pipe_closed() -> int:
    """The reader of stdout closed the pipe: end quietly. stdout is pointed at /dev/null so that
    the interpreter's flush at exit does not fail a second time with its own traceback."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):       # no file descriptor behind sys.stdout
        pass
    return PIPE_CLOSED


# Options that take a number. argparse reads "-1e-3" (a negative number in exponent form, or
# -inf) after one of them as an option of its own and says "expected one argument"; joined as
# --opt=-1e-3 the value reaches the command, which says what range it needs.
_NUMERIC = frozenset({"--sample-period", "--min-period", "--horizon", "--rtol", "--atol", "--max-steps",
                      "--max-simulations", "--order", "--agents", "--agent", "--workers", "--samples",
                      "--trials", "--seed"})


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
    parser = _parser()
    # `synth --order 3 --plant spec.yaml` is the generate command; a first word that is no option
    # and no command is a mistyped command (generate takes no positional argument).
    if argv and argv[0] not in COMMANDS and not argv[0].startswith("-"):
        parser.error(f"unknown command '{argv[0]}'{did_you_mean(argv[0], list(COMMANDS))}")
    if argv and argv[0] not in COMMANDS and argv[0] not in ("-h", "--help", "--version"):
        argv.insert(0, "generate")
    args, extra = parser.parse_known_args(argv)
    if extra:
        sub = _subparser(parser, args.command)
        (sub or parser).error(unknown_options(sub or parser, extra))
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
