"""The DDS node programs of a package: ``<P>_node.h``, ``<P>_node_common.c`` and one
``<P>_<agent>_node.c`` per agent, from templates/dds/.

They are part of the package only with ``synth --plant P --node dds`` (the Makefile then has
a ``nodes`` target). The node runs its agent's generated ``step()`` unchanged: what a node
computes is what the package computes.
"""

from __future__ import annotations

import re
import subprocess
from collections.abc import Callable, Sequence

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


# A ROS 2 name token (design.ros2.org "Topic and Service name mapping"): letters, digits and
# underscores, not starting with a digit, no double underscore, no trailing underscore; as a C
# identifier too, since it is pasted into the generated C's topic strings.
_ROS2_TOKEN = re.compile(r"[A-Za-z][A-Za-z0-9]*(_[A-Za-z0-9]+)*")
ROS2_TYPE = "Sample"                # the one message type: <pkg>/msg/Sample


def check_ros2_namespace(namespace: str) -> str:
    """The namespace of ``--ros2``, checked as a ROS 2 name token and a C identifier."""
    if not (isinstance(namespace, str) and len(namespace) <= 64 and _ROS2_TOKEN.fullmatch(namespace)):
        raise SpecError(f"the ROS 2 namespace {namespace!r} is not a ROS 2 name: use letters, digits and single "
                        "underscores, starting with a letter (at most 64 characters, e.g. synth_paper)",
                        field="--ros2-namespace")
    return namespace


def ros2_package(prefix: str) -> str:
    """The ROS 2 interface package of plant ``prefix``: ``<prefix>_msgs``, lower case (a ROS 2
    package name: lower-case letters, digits, single underscores)."""
    pkg = f"{prefix.lower()}_msgs"
    if not re.fullmatch(r"[a-z][a-z0-9]*(_[a-z0-9]+)*", pkg):
        raise SpecError(f"the plant name {prefix!r} makes no ROS 2 package name ({pkg!r}): rename it with letters, "
                        "digits and single underscores, starting with a letter", field="name")
    return pkg


def topic_names(prefix: str, names: Sequence[str], namespace: str | None) -> dict:
    """The DDS topic names of the nodes and the plant process: ``<P>_<agent>``, ``<P>_plant_<agent>``
    and ``<P>_leader``; with ``--ros2``, ``rt/<namespace>/<agent>/state``, ``.../plant`` and
    ``rt/<namespace>/leader`` (the DDS names of ROS 2 topics /<namespace>/<agent>/state ...)."""
    if namespace is None:
        return {"out": {a: f"{prefix}_{a}" for a in names}, "plant": {a: f"{prefix}_plant_{a}" for a in names},
                "leader": f"{prefix}_leader", "out_pattern": f"{prefix}_<agent>",
                "plant_pattern": f"{prefix}_plant_<agent>"}
    ns = f"rt/{namespace}"
    return {"out": {a: f"{ns}/{a}/state" for a in names}, "plant": {a: f"{ns}/{a}/plant" for a in names},
            "leader": f"{ns}/leader", "out_pattern": f"{ns}/<agent>/state", "plant_pattern": f"{ns}/<agent>/plant"}


def ros2_context(prefix: str, names: Sequence[str], namespace: str | None) -> dict:
    """What the node templates need of the wire: topic names, the type's name, the namespace."""
    if namespace is None:
        return {"topics": topic_names(prefix, names, None), "type_name": f"{prefix}::msg", "ros2": None,
                "ros2_pkg": None}
    pkg = ros2_package(prefix)
    for a in names:
        if not _ROS2_TOKEN.fullmatch(a):
            raise SpecError(f"agent {a!r} makes no ROS 2 topic name: rename it with letters, digits and single "
                            "underscores, starting with a letter, or drop --ros2", field="agents")
    return {"topics": topic_names(prefix, names, check_ros2_namespace(namespace)),
            "type_name": f"{pkg}::msg::dds_::{ROS2_TYPE}_", "ros2": namespace, "ros2_pkg": pkg}


def out_degrees(model: ApiModel) -> dict[int, int]:
    """How many agents hear each agent (the readers of its topic, besides the plant)."""
    deg = {a.index: 0 for a in model.agents}
    for a in model.agents:
        for j in a.neighbors:
            deg[j] += 1
    return deg


def message_length(model: ApiModel) -> int:
    """The message payload: a node's reply (n filter states, u and a send flag per out-edge), and the plant's lock-step
    message to agent i (x_i and each in-neighbour's n filter states); at least MSG_V."""
    in_degree = max((len(a.neighbors) for a in model.agents), default=0)
    heard = [j for a in model.agents for j in a.neighbors]
    out_degree = max((heard.count(j) for j in set(heard)), default=0)     # a reply's send flags, one per out-edge
    return max(MSG_V, model.n + 1 + out_degree, model.n * (1 + in_degree))


def node_files(model: ApiModel, render: Callable[[str, dict], str], ctx: dict,
               ros2: str | None = None) -> dict[str, str]:
    """The node programs' files by name; ``render(template, context)`` renders one template.
    ``ros2``: the namespace of ``--ros2`` (the nodes then speak as ROS 2 nodes, and the files
    include the ROS 2 interface package ``<P>_msgs/`` with ``msg/Sample.msg``)."""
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
    check("node-dds", (["leader-input"] if model.leader_input else []) + [model.precision.name]
          + (["ros2"] if ros2 is not None else []))
    P = model.prefix
    deg = out_degrees(model)
    ctx = {**ctx, "msg_v": msg_v, **ros2_context(P, [a.name for a in model.agents], ros2)}
    files = {f"{P}_node.h": render("dds/node.h.j2", ctx),
             f"{P}_node_common.c": render("dds/node_common.c.j2", ctx)}
    for a in model.agents:
        outs = [(b.index, b.name) for b in model.agents if a.index in b.neighbors]     # its out-edges
        files[f"{a.ident}_node.c"] = render("dds/node.c.j2", {**ctx, "a": a, "out_degree": deg[a.index],
                                                              "outs": outs})
    if ros2 is not None:
        pkg = ctx["ros2_pkg"]
        for name in ("package.xml", "CMakeLists.txt", f"msg/{ROS2_TYPE}.msg"):
            files[f"{pkg}/{name}"] = render(f"dds/ros2_{name.replace('/', '_')}.j2", ctx)
    return files
