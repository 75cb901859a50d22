"""The FMUs of a package (``synth --plant P --fmu``): what composes, checked in one place, and
one :class:`~synth.emit.fmu.render.RenderedFmu` per agent."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any

from synth.compose import check, require
from synth.emit.backends.c.api import ApiModel
from synth.emit.fmu.build import require_toolchain
from synth.emit.fmu.model import check_fmi
from synth.emit.fmu.render import RenderedFmu, render_fmu
from synth.errors import SpecError


def check_fmu_options(fmi: int | None, sample_period: float | None, enabled: bool) -> None:
    """Refuse, before any derivation, FMU options that cannot make an FMU (one line, exit 2),
    and a host that cannot build one. Without a sample period (given or from
    --sample-period-result) the FMUs take theirs from the master: each doStep(h) is one sample of Ts = h."""
    check_fmi(fmi)
    if not enabled:
        if fmi is not None:
            raise SpecError("--fmi chooses the FMI version of --fmu; add --fmu or drop --fmi", field="--fmi")
        if sample_period is not None:
            raise SpecError("--sample-period is the fixed step of --fmu's FMUs; add --fmu or drop it",
                            field="--sample-period")
        return
    if sample_period is not None and not (math.isfinite(sample_period) and sample_period > 0):
        raise SpecError(f"the sample period must be a positive number of seconds, not {sample_period!r}",
                        field="--sample-period")
    require_toolchain()


def fmu_settings(design, precision: str, enabled: bool, fmi: int | None, sample_period: float | None,
                 record: Mapping[str, Any] | None) -> dict[str, Any] | None:
    """The ``fmu`` argument of :func:`synth.emit.package.render` (None without --fmu), after the
    composition table's check (before the derivation)."""
    if not enabled:
        return None
    require("fmu", design, precision=precision)
    ts = sample_period if sample_period is not None else (record or {}).get("sample_period")
    return {"fmi": fmi if fmi is not None else 3, "sample_period": ts}


def fmu_record(fmu: Mapping[str, Any] | None, fmus: tuple[RenderedFmu, ...]) -> dict[str, Any]:
    """The manifest's ``fmu`` entry (nothing without --fmu: the other manifests are unchanged)."""
    if fmu is None or not fmus:
        return {}
    ts = fmu.get("sample_period")
    return {"fmu": {"fmi": int(fmu["fmi"]), "sample_period": None if ts is None else float(ts),
                    "files": [f.name for f in fmus]}}


def fmu_files(model: ApiModel, files: Mapping[str, str], fmu: Mapping[str, Any] | None, design,
              render: Callable[[str, dict], str], banner: str) -> tuple[RenderedFmu, ...]:
    """One FMU per agent of ``model``, from the rendered package ``files`` (none for ``fmu`` None)."""
    if fmu is None:
        return ()
    version = int(fmu.get("fmi", 3))
    ts = fmu.get("sample_period")
    check_fmi(version)
    if ts is not None and not (isinstance(ts, (int, float)) and math.isfinite(ts) and ts > 0):
        raise SpecError(f"the sample period must be a positive number of seconds, not {ts!r}", field="--sample-period")
    # What the FMUs cannot carry is the composition table's (synth.compose); generate asks it
    # before the derivation, this is for a caller of render().
    check("fmu", (["leader-input"] if model.leader_input else []) + [model.precision.name])
    return tuple(render_fmu(model, a, files, version=version,
                                 ts=None if ts is None else float(ts), digest=design.digest,
                            banner=banner, render=render) for a in model.agents)
