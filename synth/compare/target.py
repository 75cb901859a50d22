"""What one law costs in firmware: operations per call, Cortex-M4 .text, instructions per step().

Each figure is for the first agent (one node of the network). A figure that needs a tool the
machine lacks is None with the reason beside it, never a guess.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import tempfile
from pathlib import Path

from synth.errors import SynthError
from synth.law.backstepping import DerivedLaw, operations
from synth.pil.build import ARM_CC, ARM_SIZE, QEMU

# The PIL probe: a short stretch of the loop at a fixed period, enough samples for a median.
PIL_PERIOD = 1e-3
PIL_HORIZON = 0.05


def ops(law: DerivedLaw) -> int:
    """The elementary operations of one control call of the first agent: every output the C's
    control function computes (u, ubar, theta_hat', chi', the errors, the funnel coordinate and,
    for a law with its own states, w'), counted as benchmarks/derive.py counts them."""
    f = law.agents[0].control_raw
    return operations(f, tuple(f.name_out()))


def text_bytes(law: DerivedLaw) -> tuple[int | None, str | None]:
    """The Cortex-M4F ``.text`` bytes (arm-none-eabi-size's text column) of the first agent's
    object, single precision, compiled with the flags of the package's ``make cortex-m4`` (less
    -fstack-usage, which changes no code): the object the PIL image links, so after
    :func:`pil_instructions` it comes from the object cache (synth.pil.objects) with no compile.
    (None, reason) without the cross compiler or when the compile fails."""
    from synth.pil.build import agent_object
    for tool in (ARM_CC, ARM_SIZE):
        if shutil.which(tool) is None:
            return None, f"{tool} not found"
    with tempfile.TemporaryDirectory(prefix="synth-compare-") as tmp:
        try:
            obj = agent_object(law, "float", Path(tmp))
        except SynthError as exc:
            return None, f"cross-compiling failed: {exc}"
        r = subprocess.run([ARM_SIZE, obj.name], cwd=tmp, capture_output=True, text=True)
    m = re.search(rf"^\s*(\d+)\s+\d+\s+\d+\s+\d+\s+[0-9a-f]+\s+{re.escape(obj.name)}\s*$", r.stdout, re.M)
    if r.returncode != 0 or m is None:
        return None, f"{ARM_SIZE} failed (exit {r.returncode})"
    return int(m.group(1)), None


def pil_instructions(law: DerivedLaw, case: str, sample_period: float | None) -> tuple[float | None, str | None]:
    """The median instructions of the first agent's ``step()`` on the emulated Cortex-M4F
    (float), over the first :data:`PIL_HORIZON` s of ``case`` at ``sample_period`` (default
    :data:`PIL_PERIOD`); (None, reason) without QEMU or the cross compiler, or when the run
    failed before a sample."""
    from synth.pil import pil
    for tool in (ARM_CC, QEMU):
        if shutil.which(tool) is None:
            return None, f"{tool} not found"
    Ts = PIL_PERIOD if sample_period is None else sample_period
    horizon = max(PIL_HORIZON, 20 * Ts)
    agent = law.agents[0].name
    try:
        r = pil(law.design, Ts, case=case, precision="float", agents=agent, horizon=horizon, quiet=True, law=law)
    except SynthError as exc:
        return None, f"PIL run failed: {exc}"
    cost = r.block["pil"]["cases"].get(case, {}).get("instructions_per_step", {}).get(agent)
    if not cost:
        return None, "the PIL run stopped before its first sample"
    return float(cost["median"]), None


def safe_period(law: DerivedLaw, case: str, horizon: float | None) -> tuple[float | None, str | None]:
    """The largest sample period :func:`synth.simulate.sample_period` confirms for ``case``."""
    from synth.simulate import sample_period
    r = sample_period(law.design, case=case, law=law, quiet=True, horizon=horizon)
    return (r.sample_period, None) if r.refusal is None else (None, r.refusal)
