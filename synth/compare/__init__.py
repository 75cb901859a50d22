"""``synth compare``: the same plant under several tracking laws, simulated and measured side by side.

:func:`compare` loads and checks the specs (:mod:`synth.compare.specs`: alike but for the
law), simulates each through :func:`synth.simulate.simulate` (the generated C, continuous
time), measures each run (:mod:`synth.compare.metrics`) and each law's firmware cost
(:mod:`synth.compare.target`), and writes compare.json, compare.md and the overlays
(:mod:`synth.compare.write`, :mod:`synth.compare.overlay`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from synth.compare import metrics, target
from synth.compare.specs import ComparedSpec, law_rank, load_compared
from synth.compare.tuned import TunedLaws, with_tuned
from synth.compare.write import check_compare_out, markdown, stopped, table, write_compare
from synth.law.backstepping import derive
from synth.simulate import simulate
from synth.simulate.options import SimulationOptions

__all__ = ["CompareResult", "compare", "markdown", "stopped", "table"]

DEFINITIONS = (
    "one row per law and case, worst agent unless said; eps = x_1 - yhat (the law's own tracking error); "
    "peak_u = max |u| (u as applied: within u_max, 0 after a non-OK status); peak_u_command = max |u| the "
    "law asked for before the actuator limit; u_saturated_fraction = share of the simulated time u sat at "
    "the limit (time-weighted, worst agent); rms_u = sqrt(mean u^2) over time; tv_u = sum |u[k+1] - u[k]| "
    "over the stored record per second; worst_eps_ratio = max |eps|/beta_2; worst_zbar_ratio = max |zbar|/rho "
    "(the filter, alike for every law); ise = sum over agents of int eps^2 dt; settle_s = time from which "
    "every |eps| stays within beta_2's pinf; ops = operations of one control call of agent 1 "
    "(every output of its CasADi graph); text_bytes = Cortex-M4F .text of "
    "agent 1's object (float, -Os); pil_instructions = median instructions of agent 1's step() under QEMU "
    f"over {target.PIL_HORIZON:g} s at Ts = {target.PIL_PERIOD:g} s (or safe_ts); safe_ts = the largest "
    "sample period synth sample-period confirms")


@dataclass(frozen=True)
class CompareResult:
    """The comparison: ``doc`` is compare.json's content; ``runs`` the simulations by (law, case)."""
    doc: dict
    runs: dict
    out: Path | None

    @property
    def held(self) -> bool:
        return all(r["held"] for r in self.doc["rows"])


def _firmware(law, case: str, *, on_target: bool, ts: float | None) -> tuple[dict, dict]:
    row: dict = {"ops": target.ops(law)}
    notes: dict = {}
    if not on_target:
        row["text_bytes"] = row["pil_instructions"] = None
        notes["text_bytes"] = notes["pil_instructions"] = "not measured (--host-only)"
        return row, notes
    # The PIL probe first: its image compiles agent 1's object in the same compiler call as the
    # harness, and the .text probe then reads that object from the cache (synth.pil.objects).
    pil = target.pil_instructions(law, case, ts)
    for key, (v, why) in (("text_bytes", target.text_bytes(law)), ("pil_instructions", pil)):
        row[key] = v
        if why is not None:
            notes[key] = why
    return row, notes


def _period_search(law, cres, horizon: float | None) -> tuple[float | None, str | None]:
    """The law's safe sample period on the case, unless its continuous-time run already broke a
    bound: no sampled run can then hold, and the search would spend its whole budget (minutes a
    law) on periods that all fail."""
    if not cres.ok:
        return None, (f"not searched: the continuous-time run is {cres.verdict}"
                      + (f" ({cres.failure.message})" if cres.failure is not None else "")
                      + ", so no sample period can keep the funnels")
    return target.safe_period(law, cres.case, horizon)


# long: a numpy docstring, then one loop over specs and cases that fills a row each
def compare(specs: Sequence[str | Path], case: str = "all", out: str | Path | None = None, *,
            order: int | None = None, horizon: float | None = None, sample_period_search: bool = False,
            on_target: bool = True, quiet: bool = True,
            report: Callable[[str], None] | None = None, tuned: TunedLaws | None = None) -> CompareResult:
    """Simulate every spec on ``case`` and measure each law.

    Parameters
    ----------
    specs : sequence of str or Path
        Spec files alike in all but ``law:``, ``name:``, ``description:`` and the agents' ``gain:``.
    case : str
        A case of the specs' ``simulation.cases``, or ``"all"``.
    out : str or Path, optional
        Write compare.json, compare.md and ``overlay_<case>.png`` there, atomically.
    order : int, optional
        The system order n, when the specs leave it open.
    horizon : float, optional
        Overrides the specs' ``simulation.horizon``.
    sample_period_search : bool
        Also find each law's largest safe sample period (one search per law and case: slow).
    on_target : bool
        Measure .text (arm-none-eabi-gcc) and instructions per step (QEMU); False: those are None.
    quiet : bool
        No progress bars.
    report : callable, optional
        Called with one line as each law starts.
    tuned : TunedLaws, optional
        Each law's tuned design (:func:`synth.tune.compare.compare_tuned` makes it): those are
        compared, compare.json gets its ``tune`` section and the folder each ``tuned_<law>.yaml``.

    Returns
    -------
    CompareResult
        Its ``doc`` is what compare.json holds.
    """
    if out is not None:
        check_compare_out(Path(out))                 # before any work
    compared = load_compared(list(specs), order)
    first = compared[0].design
    opts = SimulationOptions(case=case, horizon=horizon)
    for cs in compared:
        opts.check_design(cs.design, command="compare")        # what composes: synth.compose
    cases = opts.cases_of(first)
    if tuned is not None:
        compared = with_tuned(compared, tuned)
    rows, runs = [], {}
    for cs in sorted(compared, key=lambda c: law_rank(c.law)):
        if report is not None:
            report(f"{cs.file}: law {cs.law}")
        law = derive(cs.design)
        res = simulate(cs.design, case=case, quiet=quiet, horizon=horizon, law=law, figures=False)
        for cres in res.cases:
            runs[(cs.law, cres.case)] = cres
            ts, ts_note = _period_search(law, cres, horizon) if sample_period_search else (None, None)
            fw, notes = _firmware(law, cres.case, on_target=on_target, ts=ts)
            if ts_note is not None:
                notes["safe_ts"] = ts_note
            rows.append({"law": cs.law, "case": cres.case, "spec": cs.file,
                         **metrics.case_row(cs.design, cres), **fw, "safe_ts": ts, "notes": notes})
    rows.sort(key=lambda r: (r["case"], law_rank(r["law"])))
    doc = {"specs": [_spec_entry(c) for c in sorted(compared, key=lambda c: law_rank(c.law))],
           "cases": list(cases), "horizon": opts.horizon_of(first), "rows": rows, "definitions": DEFINITIONS}
    if tuned is not None:
        doc["tune"] = tuned.section
    if out is not None:
        from synth.compare.overlay import overlay_figure
        from synth.simulate.figure_marks import marks_of, u_limits
        names = tuple(a.name for a in first.agents)
        limits = {cs.law: u_limits(cs.design) for cs in compared}

        def draw(folder: Path) -> None:
            for c in cases:
                seq = [(law, r) for (law, cn), r in sorted(runs.items(), key=lambda kv: law_rank(kv[0][0])) if cn == c]
                overlay_figure(c, seq, names, folder / f"overlay_{c}.png", limits=[limits[law] for law, _ in seq],
                               theta=marks_of(first).theta)
            for law, text in (tuned.texts if tuned is not None else {}).items():
                (folder / f"tuned_{law}.yaml").write_text(text, encoding="utf-8")
        write_compare(Path(out), doc, draw)
    return CompareResult(doc=doc, runs=runs, out=Path(out) if out is not None else None)


def _spec_entry(c: ComparedSpec) -> dict:
    return {"file": c.file, "law": c.law, "name": c.design.name, "spec_digest": c.design.digest}

