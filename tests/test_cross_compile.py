"""`make cortex-m4` on a generated float package (issue 3, sections 4, 8 and 9).

The generated Makefile cross-compiles with arm-none-eabi-gcc -mcpu=cortex-m4
-mfpu=fpv4-sp-d16 -mfloat-abi=hard -Os -fstack-usage and prints arm-none-eabi-size and the
stack use per function. The test parses both, for specs/bench_chain.yaml at n = 3 (the
target: .text <= 16 KiB, stack <= 2 KiB) and for specs/paper.yaml, and checks that the float
object never falls back to software double arithmetic (__aeabi_d*) and needs nothing beyond
libm's float functions. Every agent has its own object (a node links that one only), so the
targets hold per agent object.

Without the cross compiler the tests skip; Debian: `apt-get install -y gcc-arm-none-eabi`
(CI installs it, see .ci/run).
"""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest
from c_harness import LIBM, make_package

TEXT_MAX = 16 * 1024
STACK_MAX = 2 * 1024

pytestmark = pytest.mark.skipif(
    shutil.which("arm-none-eabi-gcc") is None or shutil.which("arm-none-eabi-size") is None
    or shutil.which("make") is None,
    reason="arm-none-eabi-gcc/arm-none-eabi-size (Debian: gcc-arm-none-eabi) or make not on PATH")


def cortex_m4(pkg_dir: Path) -> dict:
    """``make cortex-m4``: per object file, its sizes and stack frames (and make's output)."""
    r = subprocess.run(["make", "-s", "cortex-m4"], cwd=pkg_dir, capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    table = r.stdout[r.stdout.index("filename"):] if "filename" in r.stdout else ""
    sizes = re.findall(r"^\s*(\d+)\s+(\d+)\s+(\d+)\s+\d+\s+[0-9a-f]+\s+(\S+\.o)\s*$", table, re.M)
    assert sizes, f"no arm-none-eabi-size table in:\n{r.stdout}"
    # The Makefile's own stack listing, worst first: "<bytes>  <function>  <qualifier>".
    printed = re.findall(r"^\s*(\d+)\s+(\S+)\s+(static|dynamic|dynamic,bounded)\s*$", r.stdout, re.M)
    assert printed, f"no stack listing in:\n{r.stdout}"
    objects = {}
    for text, data, bss, name in sizes:
        obj = pkg_dir / name
        frames = []
        for line in obj.with_suffix(".su").read_text().splitlines():
            loc, nbytes, qual = line.split("\t")
            frames.append((int(nbytes), loc.rsplit(":", 1)[-1], qual))
        objects[obj.stem] = {"text": int(text), "data": int(data), "bss": int(bss), "object": obj,
                             "frames": frames}
    assert len(objects) == len(list(pkg_dir.glob("*.c")))
    assert max(int(b) for b, _, _ in printed) == max(f[0] for o in objects.values() for f in o["frames"])
    return {"objects": objects, "stdout": r.stdout}


@pytest.fixture(scope="module", params=[("bench_chain", 3), ("paper", None)],
                ids=["bench_chain-n3", "paper"])
def m4(request, tmp_path_factory):
    plant, order = request.param
    pkg = make_package(tmp_path_factory.mktemp("m4"), plant, order, "float")
    agents = [f"{pkg.prefix}_{a.name}" for a in pkg.law.agents]
    return plant, agents, cortex_m4(pkg.dir)


def test_text_and_stack_within_targets(m4):
    """A node links its agent's object only: that object meets the targets on its own."""
    plant, agents, f = m4
    for name, o in f["objects"].items():
        assert o["data"] == 0 and o["bss"] == 0, f"{name}: writable static data on the target"
        # every frame is static (no VLAs or alloca)
        assert all(q == "static" for _, _, q in o["frames"]), (name, o["frames"])
    for name in agents:
        o = f["objects"][name]
        assert o["text"] <= TEXT_MAX, f"{name}: .text {o['text']} bytes > {TEXT_MAX}"
        # No recursion, and the agent's calls stay in its object, so every call chain of the
        # node uses at most the sum of the object's frames.
        total = sum(b for b, _, _ in o["frames"])
        assert total <= STACK_MAX, f"{name}: stack frames sum to {total} bytes:\n{f['stdout']}"


def test_float_object_has_no_double_emulation(m4):
    plant, agents, f = m4
    nm = shutil.which("arm-none-eabi-nm")
    if nm is None:
        pytest.skip("arm-none-eabi-nm not on PATH")
    float_libm = {s for s in LIBM if s.endswith("f")}
    entry_points = {f"{a}_{e}" for a in agents for e in ("filter", "control", "step")}
    for name, o in f["objects"].items():
        out = subprocess.run([nm, "-u", str(o["object"])], capture_output=True, text=True, check=True)
        undefined = {line.split()[-1] for line in out.stdout.splitlines() if line.strip()}
        assert not {s for s in undefined if s.startswith("__aeabi_d") or s.startswith("__aeabi_f2d")}, \
            f"{name}: software double arithmetic in the float build: {sorted(undefined)}"
        # an agent's object needs libm only; the network file also calls the agents
        allowed = float_libm if name in agents else float_libm | entry_points
        assert undefined <= allowed, f"{name}: undefined beyond libm's float functions: " \
                                     f"{sorted(undefined - allowed)}"
