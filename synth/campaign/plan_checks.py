"""The checks of a campaign's plan that need no derivation: its budget, its cases, the law
families it sweeps, what composes (:mod:`synth.compose`) and its clocks. Each refuses in one line
before anything is derived, built or run: a refused study would otherwise store every sample as an
error. Split out of :mod:`synth.campaign.run`, which calls :func:`check_budget` and
:func:`check_up_front`."""

from __future__ import annotations

from typing import Any

from synth.campaign.config import CampaignConfig
from synth.campaign.draws import design_key, point_network
from synth.campaign.trigger_sweep import check_trigger_point
from synth.compose import check, design_features
from synth.errors import SpecError
from synth.spec.model import Design


def check_up_front(cfg: CampaignConfig, spec: dict, design: Design, points: list[dict[str, Any]]) -> None:
    """Every check of a plan on the spec as given (``spec`` its plain data, ``design`` it at its
    order), in the order a user should meet them."""
    _check_cases(cfg, design)
    _check_law_needs(cfg, spec)
    _check_noise_network(cfg, design)       # before the table: its message names both fields
    _compose(cfg, design, points)
    _check_clocks(cfg, design, points)      # before any derivation: no gain changes a clock
    for point in points:                    # the trigger's numbers, as the spec's validation would
        check_trigger_point(design, point, cfg.path)


def check_budget(cfg: CampaignConfig, samples: int, points: list[dict[str, Any]], max_simulations: int,
                 max_designs: int) -> None:
    """Refuse a study past ``max_simulations`` samples or ``max_designs`` builds, before any
    derivation: each would otherwise run (or build) for hours before its first sample is stored."""
    total = samples * len(points)
    if total > max_simulations:
        raise SpecError(f"{len(points)} design points x {samples} samples = {total:.3g} simulations of "
                        f"{cfg.horizon:g} s, past the budget of {max_simulations:.0e} per campaign; lower "
                        "samples (or --samples) or the sweep's points", path=cfg.path, field="samples")
    builds = len({design_key(p) for p in points})
    if builds > max_designs:
        raise SpecError(f"the sweep makes {builds} distinct designs, each derived and compiled before any sample "
                        f"runs, past the budget of {max_designs} (the packages the build cache keeps); sweep "
                        "fewer values of the design parameters (sample_period needs no build)", path=cfg.path,
                        field="sweep.parameters")


def _check_cases(cfg: CampaignConfig, design: Design) -> None:
    """Refuse a campaign's ``cases:`` naming a case the spec's simulation does not have."""
    assert design.simulation is not None
    if cfg.cases is not None:
        missing = [c for c in cfg.cases if c not in {k.name for k in design.simulation.cases}]
        if missing:
            raise SpecError(f"the spec has no case {missing[0]!r}; its cases are "
                            f"{', '.join(k.name for k in design.simulation.cases)}", path=cfg.path,
                            field="cases", line=cfg.cases_line)


def _check_law_needs(cfg: CampaignConfig, spec: dict) -> None:
    """Refuse a sweep over a law family whose needs the spec does not meet (the known gain)."""
    from synth import families
    laws = next((v for k, v in cfg.sweep.parameters if k == "law"), ())
    raw = spec.get("agents")
    agents: list = raw if isinstance(raw, list) else []
    for fam in laws if isinstance(laws, tuple) else ():          # law is swept from a list only
        if not families.get(fam).needs_gain:
            continue
        for i, a in enumerate(agents):
            if isinstance(a, dict) and "gain" not in a:
                raise SpecError(f"sweeps law over {fam}, which needs every agent's nominal control gain, but "
                                f"agents[{i}] ({a.get('name', '?')}).gain is missing in the spec; add gain: to "
                                f"every agent or drop {fam} from the sweep", path=cfg.path,
                                field="sweep.parameters.law")


def _compose(cfg: CampaignConfig, design: Design, points: list[dict[str, Any]]) -> None:
    """What composes (:mod:`synth.compose`): a campaign's samples are sampled runs when it draws
    or sweeps a sample period; the network is the spec's, or the one it draws or sweeps."""
    sampled = cfg.draws.sample_period is not None or any("sample_period" in p for p in points)
    drawn = cfg.draws.network is not None or any(k.startswith("network.") for p in points for k in p)
    present = list(design_features(design))
    if drawn and "network" not in present:
        present.append("network")
    if cfg.draws.noise_sigma > 0:
        present.append("noise")
    check("campaign-sampled" if sampled else "campaign", present, path=design.source,
          fields={"network": "draws.network"} if drawn else None)


def _check_clocks(cfg: CampaignConfig, design: Design, points: list[dict[str, Any]]) -> None:
    """Refuse, before anything runs, a design point whose sample period and network periods
    ``synth simulate`` would refuse (a send period that is not a whole multiple of the sender's
    sample period): each of its samples would otherwise be stored as an error."""
    for point in points:
        _check_point_clocks(cfg, design, point)


def _check_point_clocks(cfg: CampaignConfig, design: Design, point: dict[str, Any]) -> None:
    ts = point.get("sample_period", cfg.draws.sample_period)
    net = point_network(design, point.get("network.period"))
    if ts is None or net is None:
        return
    try:
        net.check_periods(float(ts), tuple(a.name for a in design.agents), design.source, "simulation.network")
    except SpecError as exc:
        swept = [k for k in ("network.period", "sample_period") if k in point]
        shown = ", ".join(f"{k} = {point[k]:g}" for k in swept)
        where = f"the sweep point {shown}" if swept else f"draws.sample_period = {ts:g}"
        raise SpecError(f"{where} is one that synth simulate refuses: {exc.reason}", path=cfg.path,
                        field=f"sweep.parameters.{swept[0]}" if swept else "draws.sample_period") from None


def _check_noise_network(cfg: CampaignConfig, design: Design) -> None:
    """Measurement noise and a network do not compose (synth.simulate.run refuses the pair in
    every sample): refuse the study up front instead of running every sample as an error."""
    if cfg.draws.noise_sigma <= 0:
        return
    swept = [k for k, _v in cfg.sweep.parameters if k.startswith("network.")]
    net = design.simulation.network if design.simulation is not None else None
    ts = cfg.draws.sample_period
    where = ("draws.network" if cfg.draws.network is not None else f"sweep.parameters.{swept[0]}" if swept
             else "the spec's simulation.network" if net is not None and ts is not None and not net.is_ideal(ts)
             else None)
    if where is not None:
        raise SpecError(f"draws.noise adds measurement noise, which a networked run does not model, and {where} "
                        "gives the samples a network; drop one of the two", path=cfg.path, field="draws.noise")
