"""The DDS node programs of a package: ``<P>_node.h``, ``<P>_node_common.c`` and one
``<P>_<agent>_node.c`` per agent, from templates/dds/.

They are part of the package only with ``synth --plant P --node dds`` (the Makefile then has
a ``nodes`` target). The node runs its agent's generated ``step()`` unchanged: what a node
computes is what the package computes.
"""

from __future__ import annotations

import subprocess
from collections.abc import Callable

from synth.compose import check
from synth.emit.backends.c.api import ApiModel
from synth.emit.build import compiler
from synth.errors import GenerationError, SpecError

NODE_KINDS = ("dds",)
MSG_V = 16          # the least message payload of templates/dds/node.h.j2 (the historic one)
MSG_V_MAX = 64      # ... and the most: x_i and every in-neighbour's filter states must fit
DEBIAN_PACKAGE = "cyclonedds-dev"


def check_node_kind(kind: str | None) -> None:
    if kind is not None and kind not in NODE_KINDS:
        raise SpecError(f"unknown node kind {kind!r}; use one of {', '.join(NODE_KINDS)}", field="--node")


def require_dds() -> None:
    """Refuse in one line, naming the Debian package, when Cyclone DDS's C headers or library
    are missing (probed with the compiler synth uses: $CC, else cc, gcc or clang)."""
    cc = compiler()
    if cc is None:
        raise GenerationError("no C compiler found; the DDS nodes need one (gcc)")
    probe = subprocess.run([cc, "-x", "c", "-", "-o", "/dev/null", "-lddsc"], input=(
        "#include <dds/dds.h>\nint main(void){return dds_create_participant(0,0,0) < 0;}\n"),
        capture_output=True, text=True)
    if probe.returncode != 0:
        raise GenerationError(f"Cyclone DDS (dds/dds.h, libddsc) is not installed: install the Debian "
                              f"package {DEBIAN_PACKAGE} (apt-get install {DEBIAN_PACKAGE})")


def out_degrees(model: ApiModel) -> dict[int, int]:
    """How many agents hear each agent (the readers of its topic, besides the plant)."""
    deg = {a.index: 0 for a in model.agents}
    for a in model.agents:
        for j in a.neighbors:
            deg[j] += 1
    return deg


def message_length(model: ApiModel) -> int:
    """The message payload: a node's reply (n filter states and u), and the plant's lock-step
    message to agent i (x_i and each in-neighbour's n filter states); at least MSG_V."""
    in_degree = max((len(a.neighbors) for a in model.agents), default=0)
    return max(MSG_V, model.n + 1, model.n * (1 + in_degree))


def node_files(model: ApiModel, render: Callable[[str, dict], str], ctx: dict) -> dict[str, str]:
    """The node programs' files by name; ``render(template, context)`` renders one template."""
    msg_v = message_length(model)
    if msg_v > MSG_V_MAX:
        raise SpecError(f"a DDS node's message carries at most {MSG_V_MAX} values (n + 1, and x_i with every "
                        f"in-neighbour's n filter states); this law needs {msg_v}: lower the order or the "
                        f"in-degree", field="--node")
    if model.n + model.d_max + 1 + model.nw > 4 * msg_v:
        raise SpecError(f"a DDS node takes at most {4 * msg_v} initial state values; this law's controller has "
                        f"{model.n + model.d_max + 1 + model.nw}: lower the order", field="--node")
    # What the nodes cannot carry (leader: input, float) is the composition table's (synth.compose);
    # generate and deploy-test ask it before the derivation, this is for a caller of render().
    check("node-dds", (["leader-input"] if model.leader_input else []) + [model.precision.name])
    P = model.prefix
    deg = out_degrees(model)
    ctx = {**ctx, "msg_v": msg_v}
    files = {f"{P}_node.h": render("dds/node.h.j2", ctx),
             f"{P}_node_common.c": render("dds/node_common.c.j2", ctx)}
    for a in model.agents:
        files[f"{a.ident}_node.c"] = render("dds/node.c.j2", {**ctx, "a": a, "out_degree": deg[a.index]})
    return files
