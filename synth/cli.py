"""The ``synth`` command line: a thin layer over the library.

    synth [--order N] --plant P [--out DIR] [--precision double|float] [--force]
    synth report   --plant P [--order N] [--out FILE]
    synth eval     --plant P [--order N] --agent I --at POINT.json [--backend casadi|sympy|c]
    synth simulate --plant P [--case NAME|all] [--order N] [--out DIR] [--rtol R --atol A]
                   [--quiet] [--sample-period Ts] [--max-steps N]
    synth bounds   --plant P [--order N]

Every :class:`synth.errors.SynthError` becomes a one-line message on stderr and exit code 2.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Callable, Sequence

from .errors import SynthError

COMMANDS = ("generate", "report", "eval", "simulate", "bounds")


def _plant_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--plant", required=True, metavar="SPEC.yaml", help="plant spec file")
    p.add_argument("--order", type=int, default=None, metavar="N",
                   help="system order n (required when the spec leaves it open)")


def _parser() -> argparse.ArgumentParser:
    usage = __doc__.split("\n\n")[1]
    top = argparse.ArgumentParser(prog="synth", formatter_class=argparse.RawDescriptionHelpFormatter,
                                  description="Derive, generate and simulate distributed adaptive "
                                              "prescribed-performance controllers.",
                                  epilog="commands:\n" + usage + "\n\nErrors in a spec exit with code 2.")
    sub = top.add_subparsers(dest="command", metavar="COMMAND")

    g = sub.add_parser("generate", help="generate C and a Python wrapper (the default command)")
    _plant_args(g)
    g.add_argument("--out", type=Path, default=None, help="output folder (default generated/<plant name>)")
    g.add_argument("--precision", choices=("double", "float"), default="double")
    g.add_argument("--force", action="store_true", help="overwrite a folder with foreign or edited files")

    r = sub.add_parser("report", help="write a Markdown report of the derived law")
    _plant_args(r)
    r.add_argument("--out", type=Path, default=None, help="report file (default <plant name>_report.md)")

    e = sub.add_parser("eval", help="evaluate one agent's law at a point; prints JSON")
    _plant_args(e)
    e.add_argument("--agent", type=int, required=True, metavar="I", help="1-based agent index")
    e.add_argument("--at", required=True, metavar="POINT.json", help="the point (see README)")
    e.add_argument("--backend", choices=("casadi", "sympy", "c"), default="casadi")

    s = sub.add_parser("simulate", help="simulate the closed loop through the generated C")
    _plant_args(s)
    s.add_argument("--case", default="all", metavar="NAME|all")
    s.add_argument("--out", type=Path, default=None, help="results folder (default results/<plant name>)")
    s.add_argument("--rtol", type=float, default=None)
    s.add_argument("--atol", type=float, default=None)
    s.add_argument("--quiet", action="store_true", help="no progress bar")
    s.add_argument("--sample-period", type=float, default=None, metavar="Ts",
                   help="run the controllers through the generated step() at period Ts")
    s.add_argument("--max-steps", type=int, default=None, metavar="N",
                   help="cap on the solver's steps per case (default 50000); past it the run stops")

    b = sub.add_parser("bounds", help="print the guaranteed bounds of Proposition 1")
    _plant_args(b)
    return top


def _load(args: argparse.Namespace):
    from .spec import load_spec
    return load_spec(args.plant)


def _generate(args: argparse.Namespace) -> int:
    from .emit import generate
    result = generate(args.plant, order=args.order, out=args.out, precision=args.precision, force=args.force)
    print(f"wrote {len(result.files)} files to {result.out_dir}")
    return 0


def _report(args: argparse.Namespace) -> int:
    from .report import write_report
    design = _load(args).at_order(args.order)
    out = args.out or Path(f"{design.name}_report.md")
    write_report(design, out)
    print(f"wrote {out}")
    return 0


def _eval(args: argparse.Namespace) -> int:
    from .evaluate import evaluate
    record = evaluate(_load(args), args.agent, args.at, order=args.order, backend=args.backend)
    print(json.dumps(record))
    return 0


def _simulate(args: argparse.Namespace) -> int:
    from .results import format_result
    from .simulate import simulate
    tol = {k: v for k, v in (("rtol", args.rtol), ("atol", args.atol), ("max_steps", args.max_steps))
           if v is not None}
    spec = _load(args)
    out = args.out if args.out is not None else Path("results") / spec.name
    result = simulate(spec, case=args.case, order=args.order, out=out, quiet=args.quiet,
                      sample_period=args.sample_period, **tol)
    print(format_result(result))
    for line in result.messages():
        print(f"synth: {line}", file=sys.stderr)
    return result.exit_status


def _bounds(args: argparse.Namespace) -> int:
    from .bounds import format_bounds, guaranteed_bounds
    print(format_bounds(guaranteed_bounds(_load(args).at_order(args.order))))
    return 0


HANDLERS: dict[str, Callable[[argparse.Namespace], int]] = {
    "generate": _generate, "report": _report, "eval": _eval, "simulate": _simulate, "bounds": _bounds,
}


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    # `synth --order 3 --plant spec.yaml` is the generate command.
    if argv and argv[0] not in COMMANDS and argv[0] not in ("-h", "--help"):
        argv.insert(0, "generate")
    parser = _parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    try:
        return HANDLERS[args.command](args)
    except SynthError as exc:
        print(f"synth: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("synth: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
