"""The generated CMakeLists.txt, used the two ways a firmware tree does: add_subdirectory and
find_package after `cmake --install`, for the host and (when arm-none-eabi-gcc is installed)
for a Cortex-M4 through the generated toolchain file."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "generated" / "paper"

pytestmark = pytest.mark.skipif(shutil.which("cmake") is None, reason="cmake is not installed")

# A firmware-style node: it links its own agent only and runs one sample of the controller.
MAIN_C = r"""
#include <stdio.h>
#include "paper.h"

int main(void)
{
    const paper_real x[PAPER_N] = {0.1, 0.0};
    const paper_real y_nbr[PAPER_AGENT1_Y_NBR_LEN] = {0.0, 1.0};
    paper_state state = {{0.0, 1.0}, {0.0}, 0.0};
    paper_control_out out;
    paper_status s = paper_agent1_step(0.0, 1e-3, x, y_nbr, &state, &out);
    printf("%s %.17g\n", paper_status_name(s), (double)out.u);
    return s == PAPER_OK ? 0 : 1;
}
"""

CONSUMER = """cmake_minimum_required(VERSION 3.16)
project(node LANGUAGES C)
if(USE_INSTALLED)
  find_package(paper CONFIG REQUIRED)
else()
  add_subdirectory(${PAPER_DIR} paper)
endif()
add_executable(node main.c)
target_link_libraries(node PRIVATE paper::agent1)
# the network target links too (a host simulation inside the firmware tree)
add_library(network STATIC network.c)
target_link_libraries(network PRIVATE paper::sim)
"""

NETWORK_C = '#include "paper.h"\nconst char *network_ok(void) { return paper_status_name(PAPER_OK); }\n'


def _run(*cmd: str | Path, cwd: Path | None = None) -> str:
    proc = subprocess.run([str(c) for c in cmd], cwd=cwd, capture_output=True, text=True)
    assert proc.returncode == 0, f"{' '.join(map(str, cmd))} failed:\n{proc.stdout}\n{proc.stderr}"
    return proc.stdout


def _consumer(tmp_path: Path) -> tuple[Path, Path]:
    pkg = tmp_path / "paper"
    shutil.copytree(PACKAGE, pkg, ignore=shutil.ignore_patterns("build"))
    src = tmp_path / "node"
    src.mkdir()
    (src / "CMakeLists.txt").write_text(CONSUMER)
    (src / "main.c").write_text(MAIN_C)
    (src / "network.c").write_text(NETWORK_C)
    return pkg, src


def _configure_flags(cross: bool, pkg: Path) -> list[str]:
    flags = ["-DCMAKE_BUILD_TYPE=Release", "-DPAPER_WERROR=ON"]
    if cross:
        flags.append(f"-DCMAKE_TOOLCHAIN_FILE={pkg / 'cortex-m4.cmake'}")
    return flags


TARGETS = [pytest.param(False, id="host"),
           pytest.param(True, id="cortex-m4", marks=pytest.mark.skipif(
               shutil.which("arm-none-eabi-gcc") is None, reason="arm-none-eabi-gcc is not installed"))]


def _check_node(build: Path, cross: bool) -> None:
    node = build / "node"
    assert node.is_file()
    if cross:
        # an ARM ELF: the host cannot run it, but its header says what it is for
        header = node.read_bytes()[:20]
        assert header[:4] == b"\x7fELF" and int.from_bytes(header[18:20], "little") == 40  # EM_ARM
    else:
        out = _run(node).split()
        assert out[0] == "ok" and abs(float(out[1])) < 1e6


@pytest.mark.parametrize("cross", TARGETS)
@pytest.mark.slow
def test_add_subdirectory(tmp_path: Path, cross: bool) -> None:
    pkg, src = _consumer(tmp_path)
    build = tmp_path / "build"
    _run("cmake", "-S", src, "-B", build, f"-DPAPER_DIR={pkg}", *_configure_flags(cross, pkg))
    _run("cmake", "--build", build)
    _check_node(build, cross)
    # one library per agent: the node's link pulls in agent1 and status, not the others
    assert (build / "paper" / "libpaper_agent1.a").is_file()
    assert (build / "paper" / "libpaper_agent4.a").is_file()


@pytest.mark.parametrize("cross", TARGETS)
@pytest.mark.slow
def test_find_package_after_install(tmp_path: Path, cross: bool) -> None:
    pkg, src = _consumer(tmp_path)
    prefix = tmp_path / "prefix"
    lib_build = tmp_path / "lib-build"
    _run("cmake", "-S", pkg, "-B", lib_build, *_configure_flags(cross, pkg))
    _run("cmake", "--build", lib_build)
    _run("cmake", "--install", lib_build, "--prefix", prefix)
    config = list(prefix.glob("lib*/cmake/paper/paperConfig.cmake"))
    assert config, "paperConfig.cmake was not installed"
    assert (prefix / "include" / "paper.h").is_file()
    build = tmp_path / "build"
    _run("cmake", "-S", src, "-B", build, "-DUSE_INSTALLED=ON", f"-DCMAKE_PREFIX_PATH={prefix}",
         *_configure_flags(cross, pkg))
    _run("cmake", "--build", build)
    _check_node(build, cross)


def test_every_agent_has_a_target() -> None:
    text = (PACKAGE / "CMakeLists.txt").read_text()
    for agent in ("agent1", "agent2", "agent3", "agent4"):
        assert f"paper_target({agent} paper_{agent}.c)" in text
    assert "paper_target(sim paper_sim.c)" in text
