"""Build the PIL image: the generated package plus a harness, cross-compiled for QEMU's
mps2-an386 (a Cortex-M4 with an FPU).

The harness (start-up code, linker script, semihosting calls and a lock-step main) is
rendered from ``templates/pil/``. It is not part of the generated package: firmware links
the package's agent files only, the harness exists to run them under QEMU.
"""

from __future__ import annotations

import functools
import re
import shutil
import subprocess
from collections.abc import Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import jinja2

from synth import families
from synth.emit.cache import cached_folder
from synth.errors import GenerationError, SynthError
from synth.law.backstepping import DerivedLaw
from synth.pil.objects import compile_objects

#: As the generated Makefile's ``cortex-m4`` target (the code that ships), plus the harness's
#: own needs: no C library start-up (the harness has its own), semihosting through bkpt.
ARM_FLAGS = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-Wdouble-promotion",
             "-mcpu=cortex-m4", "-mthumb", "-mfpu=fpv4-sp-d16", "-mfloat-abi=hard", "-Os")
LINK_FLAGS = ("-nostartfiles", "--specs=nosys.specs")
ARM_CC = "arm-none-eabi-gcc"
ARM_SIZE = "arm-none-eabi-size"
QEMU = "qemu-system-arm"
#: Debian packages that provide the tools (named in the message when one is missing).
DEBIAN = {ARM_CC: "gcc-arm-none-eabi (and libnewlib-arm-none-eabi)", QEMU: "qemu-system-arm"}


class ToolMissingError(SynthError, RuntimeError):
    """A tool the PIL run needs (the cross compiler, QEMU) is not installed."""


def require_tool(tool: str) -> str:
    """The path of ``tool``, or :class:`ToolMissingError` naming the Debian package.

    Parameters
    ----------
    tool : str
        ``arm-none-eabi-gcc`` or ``qemu-system-arm``.

    Returns
    -------
    str
        The tool's path.
    """
    path = shutil.which(tool)
    if path is None:
        raise ToolMissingError(f"{tool} was not found on PATH; install it with "
                               f"`apt-get install {DEBIAN.get(tool, tool)}`")
    return path


@dataclass(frozen=True)
class PilImage:
    """A built PIL image: the ELF, and what the host protocol needs to know of it."""
    elf: Path
    n: int
    n_agents: int
    d_max: int
    precision: str
    y0_len: int = 0          #: n + 1 with ``leader: input`` (y0 travels in every request), else 0
    nw: int = 0              #: the law's own states per agent (they travel both ways), else 0
    n_edges: int = 0         #: triggered: the graph's edges, whose (sent, asked) end every reply


# One environment per process, as synth.emit.package's (building one and compiling its templates
# was 0.16 s of every PIL run, six of them in a synth compare).
@functools.cache
def _environment() -> jinja2.Environment:
    root = resources.files("synth.templates").joinpath("pil")

    def load(name: str):
        try:
            return root.joinpath(name).read_text(encoding="utf-8")
        except (FileNotFoundError, NotADirectoryError):
            return None

    return jinja2.Environment(loader=jinja2.FunctionLoader(load), undefined=jinja2.StrictUndefined,
                              trim_blocks=True, lstrip_blocks=True, keep_trailing_newline=True,
                              autoescape=False)


def _y0_len(law: DerivedLaw) -> int:
    """n + 1 when the pinned agents take the reference as an input (``leader: input``), else 0."""
    return law.n + 1 if law.design.leader_input else 0


def trigger_edges(law: DerivedLaw, trigger: list[list[list[float]]] | None) -> list[dict]:
    """The harness's triggered edges j -> i in :func:`synth.nodes.deploy_trigger.out_edges`
    order, each with its 8 values (synth.nodes.deploy_trigger.edge_values) as C99 hex literals
    (exact in the C as in the host's ctypes call); [] without a trigger."""
    if trigger is None:
        return []
    from synth.nodes.deploy_trigger import out_edges
    edges: list[dict] = []
    for j, receivers in enumerate(out_edges(law)):
        for i, vals in zip(receivers, trigger[j]):
            edges.append(dict(index=len(edges), sender=j, receiver=i, rule=int(vals[0]),
                              vals=[float(v).hex() for v in vals[1:7]], eta0=float(vals[7]).hex(),
                              label=f"{law.agents[j].name}->{law.agents[i].name}"))
    return edges


def render_harness(law: DerivedLaw, precision: str, *, fault_at: int | None = None,
                   hang_at: int | None = None, trigger: list[list[list[float]]] | None = None,
                   on_target: Sequence[bool] | None = None) -> dict[str, str]:
    """The harness files, by name, for ``law`` at ``precision``.

    Parameters
    ----------
    law : DerivedLaw
        The derived law whose package the harness drives.
    precision : str
        ``"float"`` or ``"double"``.
    fault_at, hang_at : int, optional
        Test hooks: a bus fault, or an endless loop, at that sample.
    trigger : list, optional
        Per agent, per out-edge, the 8 values of its event trigger
        (:func:`synth.nodes.deploy_trigger.edge_values`): the harness then runs each sender's
        ``<P>_<agent>_trigger()`` per out-edge before the agents step and gives each agent the
        values its in-neighbours last sent.
    on_target : sequence of bool, optional
        Per agent, whether its ``step()`` runs on the target (default: every agent). An agent
        left on the host is not called nor linked: its part of the reply is a placeholder (status
        OK, no ticks, u = 0, its states as sent) that the host replaces with its own build's step.

    Returns
    -------
    dict of str to str
        File name to text: ``pil_main.c``, ``pil_startup.c``, ``pil_semihost.h``, ``pil.ld``.
    """
    name = law.design.name
    n, N = law.n, len(law.agents)
    d_max = max(a.d for a in law.agents)
    hexdigits = 8 if precision == "float" else 16
    y0_len = _y0_len(law)
    nw = law.agents[0].nw
    edges = trigger_edges(law, trigger)
    edge_of = {(e["sender"], e["receiver"]): e["index"] for e in edges}
    ctx = dict(name=name, n=n, n_agents=N, d_max=d_max, hexdigits=hexdigits, y0_len=y0_len, nw=nw,
               uint="uint32_t" if precision == "float" else "uint64_t",
               line_max=(3 + y0_len + N * (2 * n + d_max + 6 + nw)) * (hexdigits + 2) + 24 * len(edges) + 64,
               agents=[dict(c_name=f"{name}_{a.name}", index=i, neighbors=list(a.neighbors),
                            nbr_edges=[edge_of.get((j, i)) for j in a.neighbors],
                            y0_input=bool(a.y0_input), on_target=on_target is None or bool(on_target[i]))
                       for i, a in enumerate(law.agents)],
               edges=edges,
               fault_at=fault_at, hang_at=hang_at,
               has_chi=families.of(law.design.law, law.design.law_saturation).has_chi)
    env = _environment()
    return {out: env.get_template(tpl).render(**ctx) for out, tpl in (
        ("pil_main.c", "main.c.j2"), ("pil_startup.c", "startup.c.j2"),
        ("pil_semihost.h", "pil_semihost.h.j2"), ("pil.ld", "link.ld.j2"))}


def _agent_file(name: str, agent: str) -> re.Pattern:
    """An agent's C files in the package: ``<plant>_<agent>.c`` and its units ``<plant>_<agent>_k<N>.c``."""
    return re.compile(rf"{re.escape(name)}_{re.escape(agent)}(?:_k[0-9]+)?\.c")


def package_sources(law: DerivedLaw, precision: str, folder: Path) -> list[str]:
    """Copy the generated package's C sources and header (not the host simulator's ``_sim.c``)
    into ``folder``, from the cache (the same bytes ``synth`` writes); their names, sorted."""
    pkg = cached_folder(law, precision, build=False)
    names = []
    for f in sorted(pkg.iterdir()):
        if f.suffix in (".c", ".h") and not f.name.endswith("_sim.c"):
            shutil.copyfile(f, folder / f.name)
            names.append(f.name)
    return names


def agent_object(law: DerivedLaw, precision: str, folder: Path, agent: int = 0) -> Path:
    """The Cortex-M4 object of agent ``agent``'s own file (no units), compiled with
    :data:`ARM_FLAGS` in ``folder`` (or taken from the object cache, synth.pil.objects): the
    object a PIL image of the same precision links."""
    package_sources(law, precision, folder)
    source = f"{law.design.name}_{law.agents[agent].name}.c"
    return compile_objects(require_tool(ARM_CC), ARM_FLAGS, folder, [source])[source]


def build_image(law: DerivedLaw, precision: str, folder: Path, *, fault_at: int | None = None,
                hang_at: int | None = None, trigger: list[list[list[float]]] | None = None,
                on_target: Sequence[bool] | None = None) -> PilImage:
    """Render the harness into ``folder`` and cross-compile it with the generated package.

    Parameters
    ----------
    law : DerivedLaw
        The derived law (its package comes from the cache, the same bytes ``synth`` writes).
    precision : str
        ``"float"`` or ``"double"``.
    folder : Path
        An existing, empty build folder.
    fault_at, hang_at : int, optional
        Test hooks, see :func:`render_harness`.
    trigger : list, optional
        The event triggers, see :func:`render_harness`.
    on_target : sequence of bool, optional
        The agents whose ``step()`` runs on the target, see :func:`render_harness`; the files
        of the others are not compiled.

    Returns
    -------
    PilImage
        The ELF for ``qemu-system-arm -kernel``.
    """
    cc = require_tool(ARM_CC)
    names = package_sources(law, precision, folder)
    for fname, text in render_harness(law, precision, fault_at=fault_at, hang_at=hang_at,
                                      trigger=trigger, on_target=on_target).items():
        (folder / fname).write_text(text, encoding="utf-8")
        names.append(fname)
    mask = [True] * len(law.agents) if on_target is None else [bool(m) for m in on_target]
    files = [(_agent_file(law.design.name, a.name), m) for a, m in zip(law.agents, mask)]
    # An agent left on the host is neither called nor linked (its step is the host build's).
    owners = {s: [on for pat, on in files if pat.fullmatch(s)] for s in names if s.endswith(".c")}
    sources = sorted(s for s, on in owners.items() if not on or any(on))
    try:
        objects = compile_objects(cc, ARM_FLAGS, folder, sources)
    except GenerationError as exc:
        raise GenerationError(f"the PIL image: {exc}") from None
    elf = folder / "pil.elf"
    cmd = [cc, *ARM_FLAGS, *LINK_FLAGS, "-T", "pil.ld", *(objects[s].name for s in sources), "-o", elf.name, "-lm"]
    r = subprocess.run(cmd, cwd=folder, capture_output=True, text=True)
    if r.returncode != 0:
        first = next((ln for ln in r.stderr.splitlines() if "error" in ln), r.stderr.strip()[:300])
        raise GenerationError(f"linking the PIL image failed: {first}")
    return PilImage(elf=elf, n=law.n, n_agents=len(law.agents), d_max=max(a.d for a in law.agents),
                    precision=precision, y0_len=_y0_len(law), nw=law.agents[0].nw,
                    n_edges=len(trigger_edges(law, trigger)))
