"""``synth compare --tune``: every law tuned by synth tune, with the same budget, before it is compared.

Untuned, a comparison says which law works with the gains someone wrote down; tuned, which law is
better at its best. Every spec gets the same TUNE.yaml (default: each law's own gains, a decade
either side), the same trials and the same seed, on the cases compared. The specs are checked
alike (synth.compare.specs) before any tuning, on the files as given: the tuned gains are the one
difference the tuning adds.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path

from synth.compare.specs import ComparedSpec
from synth.spec.model import loads_spec


def tune_each(compared: Sequence[ComparedSpec], paths: Sequence[str | Path], *, case: str, horizon: float | None,
              order: int | None, trials: int, config: str | Path | None, workers: int | None, quiet: bool,
              report: Callable[[str], None] | None) -> tuple[tuple[ComparedSpec, ...], dict, dict[str, str]]:
    """Each spec with its tuned design, the tune section of compare.json, and each law's tuned.yaml."""
    from synth.tune import load_tune_config, tune
    cfg = load_tune_config(config)
    out, section, texts = [], {}, {}
    for cs, path in zip(compared, paths):
        if report is not None:
            report(f"{cs.file}: tuning law {cs.law} ({trials} trials)")
        r = tune(path, cfg, None, case=case, trials=trials, horizon=horizon, order=order, workers=workers,
                 quiet=quiet)
        if r.interrupted or r.doc is None or r.tuned is None:
            raise KeyboardInterrupt         # Ctrl-C during a law's search ends the comparison: nothing written
        best = r.doc["best"]
        section[cs.law] = {"trials": r.doc["trials_run"], "seed": r.doc["seed"], "best_trial": best["number"],
                           "feasible": best["feasible"], "params": best["params"], "objective": best["objective"],
                           "baseline_held": r.doc["baseline"]["held"], "failure": best["failure"]}
        texts[cs.law] = r.tuned
        design = loads_spec(r.tuned, cs.file).at_order(cs.design.n)
        out.append(replace(cs, design=design))
    return tuple(out), section, texts
