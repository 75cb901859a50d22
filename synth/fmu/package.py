"""The FMUs of a package (``synth --plant P --fmu``): what composes, checked in one place, and
one :class:`~synth.fmu.render.RenderedFmu` per agent."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any

from synth.compose import check
from synth.emit.backends.c.api import ApiModel
from synth.errors import SpecError
from synth.fmu.model import check_fmi
from synth.fmu.render import RenderedFmu, render_fmu


def check_fmu_options(fmi: int | None, sample_period: float | None, enabled: bool, *, recorded: bool = False) -> None:
    """Refuse, before any derivation, FMU options that cannot make an FMU (one line, exit 2);
    ``recorded``: a sample-period record will give the period."""
    check_fmi(fmi)
    if not enabled:
        if fmi is not None:
            raise SpecError("--fmi chooses the FMI version of --fmu; add --fmu or drop --fmi", field="--fmi")
        if sample_period is not None:
            raise SpecError("--sample-period is the fixed step of --fmu's FMUs; add --fmu or drop it",
                            field="--sample-period")
        return
    if sample_period is None and recorded:
        return
    if sample_period is None:
        raise SpecError("--fmu needs the controllers' sample period, the FMUs' fixed step: give --sample-period "
                        "Ts (or --sample-period-result FILE, whose safe period is used)", field="--sample-period")
    if not (math.isfinite(sample_period) and sample_period > 0):
        raise SpecError(f"the sample period must be a positive number of seconds, not {sample_period!r}",
                        field="--sample-period")


def fmu_files(model: ApiModel, files: Mapping[str, str], fmu: Mapping[str, Any], design,
              render: Callable[[str, dict], str]) -> tuple[RenderedFmu, ...]:
    """One FMU per agent of ``model``, from the rendered package ``files``."""
    version = int(fmu.get("fmi", 3))
    ts = fmu.get("sample_period")
    check_fmu_options(version, ts, True)
    assert ts is not None
    # What the FMUs cannot carry is the composition table's (synth.compose); generate asks it
    # before the derivation, this is for a caller of render().
    check("fmu", (["leader-input"] if model.leader_input else []) + [model.precision.name])
    from synth.emit.package import banner
    return tuple(render_fmu(model, a, files, version=version, ts=float(ts), digest=design.digest,
                            banner=banner(design.source), render=render) for a in model.agents)
