"""The plant process of ``synth deploy-test``: the plants of one simulation case in C.

The arithmetic is the host's: CasADi prints the C of the very Function the host's sampled
run calls per sample (:func:`synth.simulate.sampled.plant_step_function`), and a small main
(templates/dds/plant.c.j2) exchanges x_i and u_i with the nodes.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import casadi as ca

from synth.emit.nodes import ros2_context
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
                cl: ClosedLoop, Ts: float, *, reference: ca.Function | None = None,
                pinned: int = 0, neighbors: tuple[tuple[int, ...], ...] = (),
                ros2: str | None = None) -> PlantProgram:
    """Print the plant process of ``case`` at period ``Ts`` into ``folder``.

    ``reference`` (``leader: input``): the host's t -> (y0, ..., y0^(n)) Function, printed
    beside the plant step; the process publishes it on the leader's topic, read by the
    ``pinned`` nodes. ``neighbors``: each agent's in-neighbours in its y_nbr order, whose filter
    states the plant's message to that agent relays (lock-step: one exchange a sample). ``ros2``:
    the namespace of ``--ros2`` (the ROS 2 topic names)."""
    G, reps, xi = plant_step_function(cl, Ts)
    fn = G.name()                       # "plant_substep", or CasADi's name for its fold
    gen = ca.CodeGenerator(f"{fn}.c", {"with_header": False, "casadi_real": "double",
                                       "casadi_int": "long long int"})
    gen.add(G)
    funcs = [G]
    ref_fn = None
    if reference is not None:
        gen.add(reference)
        funcs.append(reference)
        ref_fn = reference.name()
    text = gen.dump()
    fpath = folder / f"{fn}.c"
    fpath.write_text(text, encoding="utf-8")
    # the edges j -> i by receiver, in y_nbr order: (sender, the flag's index among the sender's out-edges)
    outs = [[i for i, nb in enumerate(neighbors) if j in nb] for j in range(len(names))]
    edges = [(j, outs[j].index(i)) for i, nb in enumerate(neighbors) for j in nb]
    first = [sum(len(nb) for nb in neighbors[:i]) for i in range(len(neighbors))]
    relays = [(i, [first[i] + q for q in range(len(nb))]) for i, nb in enumerate(neighbors) if nb]
    ctx = {"banner": banner(source), "P": prefix, "M": prefix.upper(), "n": n, "names": names,
           "case": case, "fn": fn, "reps": reps, "substeps": substeps(Ts), "nx": len(xi),
           "ref_fn": ref_fn, "n_pinned": pinned,
           "relays": relays, "edges": edges, **ros2_context(prefix, names, ros2),
           **{f"sz_{k}": max(getattr(f, f"sz_{k}")() for f in funcs) for k in ("w", "iw", "arg", "res")}}
    main = folder / f"{prefix}_plant.c"
    main.write_text(template_environment().get_template("dds/plant.c.j2").render(ctx), encoding="utf-8")
    return PlantProgram(main=main, function=fpath, nx=len(xi))
