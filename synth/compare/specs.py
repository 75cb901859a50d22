"""The specs of a comparison: one per law family, alike in everything but the law.

A comparison is only fair when the plant, the graph, the filter, the funnels and the
simulation are the same for every law. The check is on the files' parsed YAML (not on their
text, so comments and layout may differ): with ``law:``, ``name:``, ``description:`` and each
agent's ``gain:`` taken out, every spec must equal the first.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from synth import families
from synth.errors import SpecError
from synth.spec.model import Design, as_design, load_spec
from synth.spec.yamlio import load_yaml

# What may differ between the compared specs: the law and what only the law reads (the known
# gain), and the labels (the C prefix and the free text), which change no number.
FREE_TOP = ("law", "name", "description")
FREE_AGENT = ("gain",)


@dataclass(frozen=True)
class ComparedSpec:
    """One spec of a comparison: its file's name (no folder: the output names no absolute path),
    its law family and the design at its order."""
    file: str
    law: str
    design: Design


def _comparable(data: Any) -> Any:
    if not isinstance(data, dict):
        return data
    out = {k: v for k, v in data.items() if k not in FREE_TOP}
    agents = out.get("agents")
    if isinstance(agents, list):
        out["agents"] = [{k: v for k, v in a.items() if k not in FREE_AGENT} if isinstance(a, dict) else a
                         for a in agents]
    return out


def first_difference(a: Any, b: Any, where: str = "") -> str | None:
    """The path of the first field where ``a`` and ``b`` differ (``agents[0].c``), or None."""
    if isinstance(a, dict) and isinstance(b, dict):
        for k in list(a) + [k for k in b if k not in a]:
            sub = f"{where}.{k}" if where else str(k)
            if k not in a or k not in b:
                return sub
            d = first_difference(a[k], b[k], sub)
            if d is not None:
                return d
        return None
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return where or "(top level)"
        for i, (x, y) in enumerate(zip(a, b)):
            d = first_difference(x, y, f"{where}[{i}]")
            if d is not None:
                return d
        return None
    # 1 and 1.0 are the same number; True and 1 are not the same YAML value.
    same = a == b and type(a) is type(b) or (isinstance(a, int | float) and isinstance(b, int | float)
                                             and not isinstance(a, bool) and not isinstance(b, bool) and a == b)
    return None if same else (where or "(top level)")


def load_compared(paths: list[str | Path], order: int | None = None) -> tuple[ComparedSpec, ...]:
    """Load and check the specs of a comparison, in the order given.

    Raises
    ------
    SpecError
        A spec is invalid; a file is given twice; two specs use the same law family (their
        rows would share one label); or a spec differs from the first in anything but
        ``law:``, ``name:``, ``description:`` and the agents' ``gain:``.
    """
    if not paths:
        raise SpecError("synth compare needs at least one spec file", field="SPEC")
    seen_files: dict[Path, str] = {}
    seen_laws: dict[str, str] = {}
    ref: tuple[str, Any] | None = None
    out = []
    for p in paths:
        path = Path(p)
        key = path.resolve()
        if key in seen_files:
            raise SpecError(f"is given twice ({seen_files[key]} and {p}); give each spec once", path=str(p),
                            field="SPEC")
        seen_files[key] = str(p)
        spec = load_spec(path)              # every check of a spec first, with its own messages
        label = law_label(spec.law, spec.law_saturation)
        if label in seen_laws:
            raise SpecError(f"uses law: {label}, as {seen_laws[label]} does; the rows are labelled by "
                            "law, so compare one spec per law family", path=str(p), field="law")
        seen_laws[label] = str(p)
        data = _comparable(load_yaml(path)[0])
        if ref is None:
            ref = (str(p), data)
        else:
            diff = first_difference(ref[1], data)
            if diff is not None:
                raise SpecError(f"differs from {ref[0]}; compared specs may differ only in law:, name:, "
                                f"description: and the agents' gain:, so make {diff} the same as there",
                                path=str(p), field=diff)
        out.append(ComparedSpec(file=path.name, law=label, design=as_design(spec, order)))
    return tuple(out)


def law_label(law: str, saturation: str = "") -> str:
    """A row's law: the family, with its saturation strategy as ``family+strategy``."""
    return f"{law}+{saturation}" if saturation else law


def law_rank(law: str) -> tuple[int, str]:
    """The sort key of a row's law: the registry's order (the paper's law first; a saturated
    law after its family), then by name."""
    law_key = law
    law = law.split("+", 1)[0]
    names = families.names()
    return (names.index(law) if law in names else len(names), law_key)
