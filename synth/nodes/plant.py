"""The plant process of ``synth deploy-test``: the plants of one simulation case in C.

The arithmetic is the host's: CasADi prints the C of the very Function the host's sampled
run calls per sample (:func:`synth.simulate.sampled.plant_step_function`), and a small main
(templates/dds/plant.c.j2) exchanges x_i and u_i with the nodes.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import casadi as ca

from synth.emit.package import banner, template_environment
from synth.simulate.closed_loop import ClosedLoop
from synth.simulate.options import substeps
from synth.simulate.sampled import plant_step_function


@dataclass(frozen=True)
class PlantProgram:
    """The plant process's two C files in ``folder``, and what its command line needs."""
    main: Path
    function: Path
    nx: int


def write_plant(folder: Path, prefix: str, source: str, case: str, names: tuple[str, ...], n: int,
                cl: ClosedLoop, Ts: float) -> PlantProgram:
    """Print the plant process of ``case`` at period ``Ts`` into ``folder``."""
    G, reps, xi = plant_step_function(cl, Ts)
    fn = G.name()                       # "plant_substep", or CasADi's name for its fold
    gen = ca.CodeGenerator(f"{fn}.c", {"with_header": False, "casadi_real": "double",
                                       "casadi_int": "long long int"})
    gen.add(G)
    text = gen.dump()
    fpath = folder / f"{fn}.c"
    fpath.write_text(text, encoding="utf-8")
    ctx = {"banner": banner(source), "P": prefix, "M": prefix.upper(), "n": n, "names": names,
           "case": case, "fn": fn, "reps": reps, "substeps": substeps(Ts), "nx": len(xi),
           "sz_w": G.sz_w(), "sz_iw": G.sz_iw(), "sz_arg": G.sz_arg(), "sz_res": G.sz_res()}
    main = folder / f"{prefix}_plant.c"
    main.write_text(template_environment().get_template("dds/plant.c.j2").render(ctx), encoding="utf-8")
    return PlantProgram(main=main, function=fpath, nx=len(xi))
