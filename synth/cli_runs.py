"""The CLI's handlers of the commands that run processes or a search: deploy-test, fmu-test and
tune (each a thin call into the library, its console lines and its exit code)."""

from __future__ import annotations

import argparse
import signal
import sys

from synth import interrupt
from synth.words import plural


def deploy_test(args: argparse.Namespace) -> int:
    from synth.nodes.deploy import deploy_test, format_deploy
    r = deploy_test(args.plant, args.case, args.sample_period, args.horizon, order=args.order, out=args.out,
                    free_run=args.free_run, timeout=args.timeout, mcap=args.mcap,
                    ros2=args.ros2 or args.ros2_namespace is not None, ros2_namespace=args.ros2_namespace)
    print(format_deploy(r))
    return 0 if (r.held if r.free_run else r.agree) and not r.silent else 1


def fmu_test(args: argparse.Namespace) -> int:
    from synth.fmu.run import fmu_test, format_fmu_test
    r = fmu_test(args.plant, args.case, args.sample_period, args.horizon, order=args.order, out=args.out,
                 fmi=args.fmi, mcap=args.mcap)
    print(format_fmu_test(r))
    return 0 if r.agree else 1


def tune(args: argparse.Namespace) -> int:
    from synth.tune import load_tune_config, tune
    from synth.tune.write import markdown
    cfg = load_tune_config(args.config)
    r = tune(args.plant, cfg, args.out, case=args.case, trials=args.trials, seed=args.seed, horizon=args.horizon,
             order=args.order, workers=args.workers, scheduler=args.scheduler, quiet=args.quiet)
    # The search keeps the best so far on an interrupt, and says which signal it was (130 or 143).
    how = "terminated (SIGTERM)" if interrupt.Interrupt.signum == signal.SIGTERM else "interrupted"
    code = 128 + int(interrupt.Interrupt.signum)
    if r.doc is None:
        print(f"synth: {how} before the first trial finished; nothing written", file=sys.stderr)
        return code
    best = r.doc["best"]
    print(markdown(r.doc).split("\n\n", 2)[1])
    print(f"best: trial {best['number']}, " + ("holds" if best["feasible"] else f"does not hold: {best['failure']}"))
    print(f"results in {args.out} (tuned.yaml, tune.json, tune.md, convergence.png)")
    if r.interrupted:
        print(f"synth: {how} after {plural(r.doc['trials_run'], 'trial')}; {args.out} holds the best so far",
              file=sys.stderr)
        return code
    return r.exit_status
