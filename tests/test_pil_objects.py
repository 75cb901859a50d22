"""The Cortex-M4 object cache (synth.pil.objects): the same sources give the same objects and a
byte-identical image without a compile; a tampered or stale object is compiled again, never used;
the cache folder is trusted as the package cache is. And what uses it: a PIL image for agent 1 alone
links agent 1 alone; compare's .text is the package's own `make cortex-m4` figure."""

from __future__ import annotations

import hashlib
import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from synth.errors import OutputError
from synth.pil import build, objects

ROOT = Path(__file__).resolve().parent.parent
SPEC = ROOT / "specs" / "compare" / "ppc-known-gain.yaml"

pytestmark = pytest.mark.skipif(shutil.which("arm-none-eabi-gcc") is None,
                                reason="needs arm-none-eabi-gcc (Debian: gcc-arm-none-eabi)")


@pytest.fixture(scope="module")
def law():
    from synth.law.backstepping import derive
    from synth.spec.model import as_design
    return derive(as_design(SPEC))


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("SYNTH_CACHE", str(tmp_path / "cache"))
    return tmp_path / "cache" / objects.FOLDER


@pytest.fixture
def compiles(monkeypatch):
    """The source files of every compile call (``-c``) from here on."""
    seen: list[list[str]] = []
    real = objects.subprocess.run

    def run(cmd, *a, **k):
        if "-c" in cmd:
            seen.append([c for c in cmd if c.endswith(".c")])
        return real(cmd, *a, **k)

    monkeypatch.setattr(objects.subprocess, "run", run)
    return seen


def _image(law, folder: Path, **kw) -> bytes:
    folder.mkdir()
    return build.build_image(law, "float", folder, **kw).elf.read_bytes()


def test_a_rebuilt_image_is_byte_identical_and_compiles_nothing(law, cache, compiles, tmp_path):
    first = _image(law, tmp_path / "a")
    assert len(compiles) == 1 and len(compiles[0]) == 7      # one compiler call: 4 agents, status, 2 of the harness
    again = _image(law, tmp_path / "b")
    assert len(compiles) == 1 and again == first
    # and the same bytes as the image built the old way: every source in one gcc call, no cache
    d = tmp_path / "b"
    srcs = sorted(p.name for p in d.glob("*.c"))
    subprocess.run([build.ARM_CC, *build.ARM_FLAGS, *build.LINK_FLAGS, "-T", "pil.ld", *srcs, "-o", "direct.elf",
                    "-lm"], cwd=d, check=True)
    assert (d / "direct.elf").read_bytes() == first
    assert oct(os.stat(cache).st_mode & 0o777) == "0o700"


def test_a_tampered_object_or_record_is_compiled_again_not_used(law, cache, compiles, tmp_path):
    first = _image(law, tmp_path / "a")
    objs = sorted(cache.glob("*.o"))
    victim = objs[0]
    data = bytearray(victim.read_bytes())
    data[len(data) // 2] ^= 0xFF
    victim.write_bytes(bytes(data))                                 # a tampered object
    (cache / objs[1].name).with_suffix(".sha256").write_text("0" * 64 + "\n")    # a record that lies
    assert _image(law, tmp_path / "b") == first
    assert len(compiles) == 2 and len(compiles[1]) == 2             # exactly those two, in one call
    for o in objs[:2]:                                              # rewritten with the right bytes
        assert o.with_suffix(".sha256").read_text().strip() == hashlib.sha256(o.read_bytes()).hexdigest()


def test_a_changed_header_or_flag_is_a_new_key(law, cache, tmp_path):
    d = tmp_path / "src"
    d.mkdir()
    (d / "a.h").write_text("#define K 1\n")
    (d / "a.c").write_text('#include "a.h"\nint f(void) { return K; }\n')
    cc = build.ARM_CC
    k = objects.object_key(cc, build.ARM_FLAGS, d, "a.c")
    assert objects.object_key(cc, build.ARM_FLAGS, d, "a.c") == k
    assert objects.object_key(cc, (*build.ARM_FLAGS, "-O2"), d, "a.c") != k
    (d / "a.h").write_text("#define K 2\n")                           # a stale object is never found
    assert objects.object_key(cc, build.ARM_FLAGS, d, "a.c") != k


def test_a_cache_folder_others_can_write_is_refused(cache):
    cache.parent.mkdir(mode=0o700)
    objects.object_folder()
    os.chmod(cache, 0o777)
    with pytest.raises(OutputError, match="writable by group and others"):
        objects.object_folder()


def test_the_least_recently_used_objects_are_pruned(cache, tmp_path):
    cache.parent.mkdir(mode=0o700)
    store = objects.object_folder()
    for i in range(5):
        objects._store(store, f"{i:064x}", b"obj%d" % i)
        os.utime(store / f"{i:064x}.o", ns=(i * 10**9, i * 10**9))
    removed = objects.prune(store, keep=2)
    assert sorted(p.name for p in removed) == [f"{i:064x}.o" for i in range(3)]
    assert sorted(p.name for p in store.iterdir()) == sorted(f"{i:064x}{s}" for i in (3, 4) for s in (".o", ".sha256"))


def test_an_image_for_agent_1_links_agent_1_alone(law, cache, compiles, tmp_path):
    _image(law, tmp_path / "a", on_target=[True, False, False, False])
    name = law.design.name
    assert [s for s in compiles[0] if "_agent" in s] == [f"{name}_agent1.c"]
    main_c = (tmp_path / "a" / "pil_main.c").read_text()
    assert f"{name}_agent1_step" in main_c and f"{name}_agent2_step" not in main_c


def test_compares_text_is_the_packages_make_cortex_m4_figure(law, cache, tmp_path):
    if shutil.which("make") is None:
        pytest.skip("needs make")
    from synth.compare import target
    from synth.emit.cache import cached_folder
    text, why = target.text_bytes(law)
    assert why is None
    pkg = tmp_path / "pkg"
    shutil.copytree(cached_folder(law, "float", build=False), pkg)
    node = f"{law.design.name}_{law.agents[0].name}"
    r = subprocess.run(["make", "-s", "-C", str(pkg), f"ARM_OBJ=build/cortex-m4/{node}.o", "cortex-m4"],
                       capture_output=True, text=True, check=True)
    m = re.search(rf"^\s*(\d+)\s+.*\b{node}\.o\s*$", r.stdout, re.M)
    assert m is not None and int(m.group(1)) == text


def test_an_image_without_the_pinned_agent_of_a_leader_input_spec_builds(cache, tmp_path):
    # paper_input pins agent3 (it takes y0): an image of agent1 alone reads y0 past, unused, and
    # compiles clean under -Werror (a y0 array set but not read failed it).
    from synth.law.backstepping import derive
    from synth.spec.model import as_design
    law = derive(as_design(ROOT / "tests" / "data" / "paper_input.yaml", 2))
    assert [a.y0_input for a in law.agents] == [False, False, True, False]
    _image(law, tmp_path / "a", on_target=[True, False, False, False])


def test_a_system_header_replaced_alone_is_a_new_compiler_identity(tmp_path):
    """newlib's headers come in a package of their own: upgraded alone, the objects are stale."""
    inc = tmp_path / "inc"
    (inc / "sys").mkdir(parents=True)
    (inc / "sys" / "types.h").write_text("/* 1 */\n")
    cc = tmp_path / "fake-gcc"
    cc.write_text("#!/bin/sh\nif [ \"$1\" = --version ]; then echo 'fake-gcc 1.0'; exit 0; fi\n"
                  f"printf '#include <...> search starts here:\\n {inc}\\nEnd of search list.\\n' >&2\n")
    cc.chmod(0o755)
    new = inc / "sys" / "types.h.new"
    new.write_text("/* 2 */\n")
    st = os.stat(inc / "sys")
    # A second back: the rename below then moves the folder's mtime on, whatever the clock's grain.
    os.utime(inc / "sys", ns=(st.st_atime_ns, st.st_mtime_ns - 10**9))
    objects.compiler_identity.cache_clear()
    try:
        before = objects.compiler_identity(str(cc))
        os.replace(new, inc / "sys" / "types.h")                              # as a package manager does
        objects.compiler_identity.cache_clear()
        after = objects.compiler_identity(str(cc))
    finally:
        objects.compiler_identity.cache_clear()
    assert "fake-gcc 1.0" in before and str(inc / "sys") in before
    assert after != before
