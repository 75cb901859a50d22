"""``synth compare --tune``: every law tuned by synth tune, with the same budget, before it is compared.

Untuned, a comparison says which law works with the gains someone wrote down; tuned, which law is
better at its best. Every spec gets the same TUNE.yaml (default: each law's own gains, a decade
either side), the same trials and the same seed, on the cases compared. The specs are checked
alike (synth.compare.specs) on the files as given, before any tuning: the tuned gains are the one
difference the tuning adds.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from synth.compare import CompareResult, compare
from synth.compare.specs import load_compared
from synth.compare.tuned import TunedLaws
from synth.compare.write import check_compare_out
from synth.spec.model import loads_spec
from synth.tune import load_tune_config, tune


def compare_tuned(specs: Sequence[str | Path], *, trials: int | None = None, config: str | Path | None = None,
                  workers: int | None = None, **options: Any) -> CompareResult:
    """Tune every spec's law (``trials`` each, default the config's), then :func:`synth.compare.compare`
    the tuned designs; ``options`` are compare's (case, out, order, horizon, quiet, report, ...)."""
    if options.get("out") is not None:
        check_compare_out(Path(options["out"]))          # before any search
    compared = load_compared(list(specs), options.get("order"))
    cfg = load_tune_config(config)
    quiet, report = options.get("quiet", True), options.get("report")
    designs, section, texts = {}, {}, {}
    for cs, path in zip(compared, specs):
        if report is not None:
            report(f"{cs.file}: tuning law {cs.law}")
        r = tune(path, cfg, None, case=options.get("case", "all"), trials=trials, horizon=options.get("horizon"),
                 order=options.get("order"), workers=workers, quiet=quiet)
        if r.interrupted or r.doc is None or r.tuned is None:
            raise KeyboardInterrupt         # Ctrl-C during a law's search ends the comparison: nothing written
        best = r.doc["best"]
        section[cs.law] = {"trials": r.doc["trials_run"], "seed": r.doc["seed"], "best_trial": best["number"],
                           "feasible": best["feasible"], "params": best["params"], "objective": best["objective"],
                           "baseline_held": r.doc["baseline"]["held"], "failure": best["failure"]}
        texts[cs.law] = r.tuned
        designs[cs.law] = loads_spec(r.tuned, cs.file).at_order(cs.design.n)
    return compare(specs, tuned=TunedLaws(designs=designs, section=section, texts=texts), **options)
