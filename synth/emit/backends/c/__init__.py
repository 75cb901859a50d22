"""The C backend: CasADi prints the kernels (:mod:`.kernels`), :mod:`.api` lays out the C API,
and templates/c/ renders one translation unit per agent, the simulation and status units,
the header, the Makefile and a CMakeLists.txt with a Cortex-M4 toolchain file."""

from __future__ import annotations

from synth.emit.backend import FileSpec
from synth.emit.backends.c.api import ApiModel


class CBackend:
    name = "c"

    def files(self, model: ApiModel) -> list[FileSpec]:
        p = model.prefix
        out = [FileSpec(f"{p}.h", "c/header.h.j2")]
        # every agent's file from the one agent template
        out += [FileSpec(a.file, "c/agent.c.j2",
                         {"a": a, "kernels": a.kernels.kernels, "kernel_source": a.kernels.source})
                for a in model.agents]
        # the pieces of split kernels (high orders), one file per unit, from one template
        out += [FileSpec(a.unit_file(u), "c/unit.c.j2", {"a": a, "unit": u})
                for a in model.agents for u in a.units]
        out += [FileSpec(f"{p}_sim.c", "c/sim.c.j2"), FileSpec(f"{p}_status.c", "c/status.c.j2"),
                FileSpec("Makefile", "c/Makefile.j2"),
                # CMake for firmware trees: one library target per agent, add_subdirectory or
                # find_package after install, and a Cortex-M4 toolchain file beside it
                FileSpec("CMakeLists.txt", "c/CMakeLists.txt.j2"), FileSpec("cortex-m4.cmake", "c/cortex-m4.cmake.j2")]
        return out


BACKEND = CBackend()
