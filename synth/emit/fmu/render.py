"""The text files of one agent's FMU, rendered from templates/fmu/: modelDescription.xml, the
FMI wrapper in C (sources/<P>_<agent>_fmi3.c or _fmi2.c) beside the package's own header and
the agent's C files, and for FMI 3 sources/buildDescription.xml. A pure value, like the
package: the same spec, period and FMI version give the same text. The binary is
:mod:`synth.emit.fmu.build`'s."""

from __future__ import annotations

import hashlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass

from synth.emit.backends.c.api import AgentApi, ApiModel
from synth.emit.fmu.model import Layout, Variable, layout
from synth.emit.fmu.stubs import stubs
from synth.version import __version__

PLATFORM = {3: "x86_64-linux", 2: "linux64"}       # the binaries/ folder of each FMI version


@dataclass(frozen=True)
class RenderedFmu:
    """One agent's FMU before its binary: the archive's text files by path and the C sources
    to compile (paths under sources/)."""
    name: str                    # <P>_<agent>.fmu
    model_identifier: str
    version: int
    files: Mapping[str, str]
    sources: tuple[str, ...]

    @property
    def binary(self) -> str:
        return f"binaries/{PLATFORM[self.version]}/{self.model_identifier}.so"


def _num(x: float) -> str:
    """A double as XML and C both read it back exactly (Python's shortest round-trip form)."""
    return repr(float(x))


def token(digest: str, a: AgentApi, version: int, ts: float | None) -> str:
    """The instantiation token (FMI 3) or GUID (FMI 2): a digest of what the FMU is, as a GUID."""
    period = "variable" if ts is None else _num(ts)
    h = hashlib.sha256(f"{digest}|{a.name}|fmi{version}|{period}".encode()).hexdigest()
    return f"{{{h[:8]}-{h[8:12]}-{h[12:16]}-{h[16:20]}-{h[20:32]}}}"


def _fmi2_variables(L: Layout) -> tuple[Variable, ...]:
    status = Variable("status", L.status_vr, "output", "discrete", "status of the step behind u: 0 ok, 1 "
                      "performance funnel left, 2 non-finite input, 3 non-finite output")
    return L.inputs + L.parameters + L.outputs + (status,)


def render_fmu(model: ApiModel, a: AgentApi, package_files: Mapping[str, str], *, version: int, ts: float | None,
               digest: str, banner: str, render: Callable[[str, dict], str], yhat0=None) -> RenderedFmu:
    """Agent ``a``'s FMU files; ``package_files`` are the rendered package's, ``render(template,
    context)`` renders one template (synth.emit.package's strict environment); ``ts`` None:
    no fixed step, each doStep(h) takes one sample of Ts = h."""
    L = layout(model, a, ts, yhat0)
    P = model.prefix
    wrapper = f"{a.ident}_fmi{version}.c"
    sources = (*a.files, wrapper)
    tok = token(digest, a, version, ts)
    feed = " ".join(str(v.vr) for v in L.inputs)
    kinds = " ".join("dependent" for _ in L.inputs)
    variables2 = _fmi2_variables(L)
    index2 = {v.name: k + 1 for k, v in enumerate(variables2)}
    through = {v.vr for v in L.feedthrough}

    def deps3(v: Variable | None) -> str:
        if v is None or v.vr in through:          # u and the status follow every input at once
            return f' dependencies="{feed}" dependenciesKind="{kinds}"' if feed else ' dependencies=""'
        return ' dependencies=""'                 # the controller state: only doStep changes it

    def deps2(v: Variable) -> str:
        if v.name == "status" or v.vr in through:
            ix = " ".join(str(index2[i.name]) for i in L.inputs)
            return f' dependencies="{ix}" dependenciesKind="{kinds}"' if ix else ' dependencies=""'
        return ' dependencies=""'

    safe_banner = banner.replace("--", "- -")     # an XML comment may not hold "--"
    reals = [0.0] * L.n_real
    for v in L.inputs + L.parameters + L.outputs:
        reals[v.vr] = v.start if v.start is not None else 0.0
    ctx = {"banner": safe_banner, "P": P, "M": model.macro, "a": a, "L": L, "n": model.n, "nw": model.nw,
           "token": tok, "ts": None if ts is None else _num(ts), "num": _num, "version": __version__,
           "sources": sources,
           "stubs": stubs(version), "starts": [_num(x) for x in reals], "deps3": deps3, "deps2": deps2,
           "variables2": variables2, "index2": index2,
           "description": f"agent {a.name} of plant {P}: the distributed adaptive controller's step() at "
                          + ("a fixed sample period" if ts is not None else "the communication step size")
                          + f", from {model.source}"}
    files = {"modelDescription.xml": render(f"fmu/model_description{version}.xml.j2", ctx),
             f"sources/{wrapper}": render(f"fmu/fmi{version}.c.j2", ctx),
             f"sources/{P}.h": package_files[f"{P}.h"]}
    for f in a.files:
        files[f"sources/{f}"] = package_files[f]
    if version == 3:
        files["sources/buildDescription.xml"] = render("fmu/build_description.xml.j2", ctx)
    return RenderedFmu(name=f"{a.ident}.fmu", model_identifier=a.ident, version=version,
                       files=dict(sorted(files.items())), sources=tuple(sources))
