"""cppcheck's MISRA C:2012 add-on on the generated C (issue 8, section 6).

The add-on reports rule numbers without the rule texts (which MISRA licenses separately).
Every rule it reports must be one of the documented deviations below, where it is allowed;
any other rule, or a deviation outside its place, fails the test. The packages cover
double and float, an actuator limit (its if / else if chain), a multi-agent network with a
pinned agent that hears no one, and n = 1 with one agent (sizes that multiply by 1), and a
kernel split into pieces in extra translation units (``<agent>_k<N>.c``, forced at n = 2).
"""

from __future__ import annotations

import re
import shutil
import subprocess
from collections import Counter
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

import synth
from synth import emit
from synth.emit.backends.c import kernels as K

ROOT = Path(__file__).resolve().parents[1]

# rule -> (why it is kept, where it may occur: "header", "kernels" (CasADi's text) or "any")
DEVIATIONS = {
    "2.5": ("advisory: macros of the header (agent index, neighbour count, sizes) are for the caller",
            "header"),
    "5.9": ("advisory: each agent's file is a self-contained translation unit (a node links one), so its "
            "static helpers and any kernel it shares with another agent have the same internal names "
            "in every agent's file", "any"),
    "12.3": ("advisory: CasADi declares its work variables several to a declaration", "kernels"),
    "15.5": ("advisory: the status checks return early, in the documented order (inputs, funnel, "
             "overflow); a single exit would add a status variable and nesting to every entry point", "any"),
}

PACKAGES = [("paper", None, "double", None), ("paper", None, "float", 0.5), ("bench_chain", 1, "double", None)]

pytestmark = pytest.mark.skipif(shutil.which("cppcheck") is None, reason="cppcheck not installed")


def _render(tmp: Path, plant: str, order, precision: str, u_max) -> Path:
    spec = ROOT / "specs" / f"{plant}.yaml"
    if u_max is not None:
        text = spec.read_text()
        spec = tmp / f"{plant}_umax.yaml"
        spec.write_text(text.replace("\nagents:", f"\nu_max: {u_max!r}\nagents:", 1))
    out = tmp / f"{plant}_{order}_{precision}_{u_max}"
    out.mkdir()
    for name, text in emit.render(synth.derive(spec, order), precision).files.items():
        if name.endswith((".c", ".h")):
            (out / name).write_text(text)
    return out


def _kernel_end(path: Path) -> int:
    """The line where the API layer starts: the lines before it are CasADi's kernels (all of
    a split kernel's unit file)."""
    if re.search(r"_k\d+$", path.stem):
        return len(path.read_text().splitlines()) + 1
    for k, line in enumerate(path.read_text().splitlines(), 1):
        if "API layer" in line:
            return k
    return 0


def misra_findings(folder: Path) -> list[tuple[Path, int, str]]:
    """One package per run: the rules on unique identifiers (5.x, 8.x) look across all files."""
    cmd = ["cppcheck", "--addon=misra", "--std=c99", "-q", "--template={file}:{line}:{id}", str(folder)]
    r = subprocess.run(cmd, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "addon" not in r.stderr.lower() or "misra-c2012" in r.stderr, r.stderr   # the add-on ran
    found = []
    for line in (r.stdout + r.stderr).splitlines():
        m = re.match(r"(.+):(\d+):misra-c2012-([\d.]+)$", line.strip())
        if m:
            found.append((Path(m.group(1)), int(m.group(2)), m.group(3)))
        elif line.strip():
            raise AssertionError(f"cppcheck reported something other than a MISRA rule: {line}")
    return found


@pytest.mark.slow
def test_generated_c_keeps_to_misra_but_the_documented_deviations(tmp_path, monkeypatch):
    folders = [_render(tmp_path, *case) for case in PACKAGES]
    # a split kernel in extra translation units (the high orders), forced small
    monkeypatch.setattr(K, "SPLIT_ABOVE", 0)
    monkeypatch.setattr(K, "PIECE_OPS", 20)
    monkeypatch.setattr(K, "UNIT_OPS", 60)
    folders.append(_render(tmp_path, "bench_chain", 2, "double", None))
    assert len(list(folders[-1].glob("bench_chain_chain_k*.c"))) >= 2
    with ThreadPoolExecutor(max_workers=2) as pool:
        found = [f for fs in pool.map(misra_findings, folders) for f in fs]
    assert any(rule == "15.5" for _, _, rule in found), "the MISRA add-on reported nothing: did it run?"
    undocumented = sorted({f"{rule} at {path.name}:{line}" for path, line, rule in found if rule not in DEVIATIONS})
    assert not undocumented, f"MISRA rules without a deviation: {undocumented[:20]}"
    misplaced = []
    for path, line, rule in found:
        where = DEVIATIONS[rule][1]
        if where == "header" and path.suffix != ".h":
            misplaced.append(f"{rule} at {path.name}:{line}")
        if where == "kernels" and not line < _kernel_end(path):
            misplaced.append(f"{rule} at {path.name}:{line}")
    assert not misplaced, f"deviations outside the place they are documented for: {misplaced[:20]}"
    # the figures of the deviations table in docs/generated-code.md (paper, double)
    paper = Counter(rule for path, _, rule in found if path.parent == folders[0])
    print("MISRA deviations, specs/paper.yaml double:", dict(sorted(paper.items())))
