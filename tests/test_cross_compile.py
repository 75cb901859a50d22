"""`make cortex-m4` on a generated float package (issue 3, sections 4, 8 and 9).

The generated Makefile cross-compiles with arm-none-eabi-gcc -mcpu=cortex-m4
-mfpu=fpv4-sp-d16 -mfloat-abi=hard -Os -fstack-usage and prints arm-none-eabi-size and the
stack use per function. The test parses both, for specs/bench_chain.yaml at n = 3 (the
target: .text <= 16 KiB, stack <= 2 KiB) and for specs/paper.yaml, and checks that the float
object never falls back to software double arithmetic (__aeabi_d*) and needs nothing beyond
libm's float functions.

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
    r = subprocess.run(["make", "-s", "cortex-m4"], cwd=pkg_dir, capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    size = re.search(r"^\s*text\s+data\s+bss\s+dec\s+hex\s+filename\s*\n"
                     r"\s*(\d+)\s+(\d+)\s+(\d+)\s+\d+\s+[0-9a-f]+\s+(\S+)\s*$", r.stdout, re.M)
    assert size, f"no arm-none-eabi-size table in:\n{r.stdout}"
    # The Makefile's own stack listing, worst first: "<bytes>  <function>  <qualifier>".
    printed = re.findall(r"^\s*(\d+)\s+(\S+)\s+(static|dynamic|dynamic,bounded)\s*$", r.stdout, re.M)
    assert printed, f"no stack listing in:\n{r.stdout}"
    su = list((pkg_dir / "build" / "cortex-m4").glob("*.su"))
    assert len(su) == 1
    frames = []
    for line in su[0].read_text().splitlines():
        loc, nbytes, qual = line.split("\t")
        frames.append((int(nbytes), loc.rsplit(":", 1)[-1], qual))
    assert max(int(b) for b, _, _ in printed) == max(f[0] for f in frames)
    return {"text": int(size.group(1)), "data": int(size.group(2)), "bss": int(size.group(3)),
            "object": pkg_dir / size.group(4), "frames": frames, "stdout": r.stdout}


@pytest.fixture(scope="module", params=[("bench_chain", 3), ("paper", None)],
                ids=["bench_chain-n3", "paper"])
def m4(request, tmp_path_factory):
    plant, order = request.param
    pkg = make_package(tmp_path_factory.mktemp("m4"), plant, order, "float")
    return plant, cortex_m4(pkg.dir)


def test_text_and_stack_within_targets(m4):
    plant, f = m4
    assert f["text"] <= TEXT_MAX, f"{plant}: .text {f['text']} bytes > {TEXT_MAX}"
    assert f["data"] == 0 and f["bss"] == 0, f"{plant}: writable static data on the target"
    # No recursion, so every call chain inside the package uses at most the sum of all frames;
    # every frame is static (no VLAs or alloca).
    total = sum(b for b, _, _ in f["frames"])
    assert total <= STACK_MAX, f"{plant}: stack frames sum to {total} bytes:\n{f['stdout']}"
    assert all(q == "static" for _, _, q in f["frames"]), f["frames"]


def test_float_object_has_no_double_emulation(m4):
    plant, f = m4
    nm = shutil.which("arm-none-eabi-nm")
    if nm is None:
        pytest.skip("arm-none-eabi-nm not on PATH")
    out = subprocess.run([nm, "-u", str(f["object"])], capture_output=True, text=True, check=True)
    undefined = {line.split()[-1] for line in out.stdout.splitlines() if line.strip()}
    assert not {s for s in undefined if s.startswith("__aeabi_d") or s.startswith("__aeabi_f2d")}, \
        f"{plant}: software double arithmetic in the float build: {sorted(undefined)}"
    float_libm = {s for s in LIBM if s.endswith("f")}
    assert undefined <= float_libm, f"{plant}: undefined beyond libm's float functions: " \
                                    f"{sorted(undefined - float_libm)}"
