"""The text table ``synth pil`` prints: agreement with the host build and instructions per step."""

from __future__ import annotations

from synth.numfmt import cell
from synth.pil.session import PilResult
from synth.words import plural


def format_pil(result: PilResult) -> str:
    """One block per case: per agent the largest |u_PIL - u_host| (absolute, relative to the
    host's peak |u|), the largest relative state difference, the worst funnel ratios and
    the instructions per step (min / median / max).

    Parameters
    ----------
    result : PilResult
        What :func:`synth.pil.pil` returned.

    Returns
    -------
    str
        The table.
    """
    b = result.block["pil"]
    lines = [f"PIL on {b['target']}, {b['precision']}, Ts = {b['sample_period']:g} s; "
             f"cost in {b['cost_unit']}"]
    for cname, c in b["cases"].items():
        a = c["agreement"]
        lines.append(f"{cname}: {plural(a['samples_compared'], 'sample')}, "
                     f"{'bit-identical' if a['bit_identical'] else 'not bit-identical'} with the host build; "
                     f"PIL wall {c['wall_s']['pil']:.3g} s for {c['simulated_s']:.4g} s simulated")
        lines.append(f"  {'agent':<12} {'max|du|':>10} {'rel du':>10} {'rel dstate':>10} {'zf max':>7} "
                     f"{'zt max':>7} {'instr min':>9} {'median':>8} {'max':>8}")
        for nm, v in a["agents"].items():
            ds = max((x["rel"] for k, x in v.items() if isinstance(x, dict) and k != "u"), default=0.0)
            f = c["worst_funnel_ratio"].get(nm, {})
            cost = c["instructions_per_step"].get(nm)
            cs = (f"{cost['min']:>9.0f} {cost['median']:>8.0f} {cost['max']:>8.0f}" if cost
                  else f"{'(host)':>9} {'':>8} {'':>8}")
            lines.append(f"  {nm:<12} {cell(v['u']['abs'], '>10.3g')} {cell(v['u']['rel'], '>10.3g')} "
                         f"{cell(ds, '>10.3g')} {cell(f.get('zeta_filter', float('nan')), '>7.3f')} "
                         f"{cell(f.get('zeta_track', float('nan')), '>7.3f')} {cs}")
        for e in c.get("packets", ()):       # an event trigger, decided on the target
            lines.append(f"  {e['edge']:<18} packets {e['sent']} of {e['asked']} on the target, "
                         f"{e['host_sent']} of {e['host_asked']} on the host"
                         f"{'' if e['agree'] else '  DIFFER'}")
        if c["failure"]:
            lines.append(f"  stopped: {c['failure']}")
    return "\n".join(lines)
