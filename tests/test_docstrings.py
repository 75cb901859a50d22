"""Every argument of the public entry points is documented (after python-control's
control/tests/docstrings_test.py).

The entry points are what ``synth/__init__.py`` exports plus the functions the README
documents. Their docstrings use numpydoc sections: functions list every argument under
``Parameters`` and say what they give back under ``Returns``; the dataclasses handed from
stage to stage list every field under ``Attributes``; exceptions with their own
constructor list its arguments under ``Parameters``. The checker below reads only the
section headers and the names at the start of each entry, which is all the check needs
(numpydoc itself would pull in Sphinx for this).
"""

from __future__ import annotations

import dataclasses
import inspect
import re

import pytest

import synth
import synth.analysis
import synth.emit
import synth.emit.period_record
import synth.evaluate
import synth.law.backstepping
import synth.simulate
import synth.simulate.period
import synth.simulate.run

FUNCTIONS = {
    "synth.derive": synth.derive,
    "synth.load_spec": synth.load_spec,
    "synth.as_design": synth.as_design,
    "synth.loads_spec": synth.loads_spec,
    "synth.PlantSpec.at_order": synth.PlantSpec.at_order,
    "synth.evaluate.evaluate": synth.evaluate.evaluate,
    "synth.emit.generate": synth.emit.generate,
    "synth.emit.render": synth.emit.render,
    "synth.simulate.simulate": synth.simulate.simulate,
    "synth.simulate.sample_period": synth.simulate.sample_period,
    "synth.simulate.period.find_sample_period": synth.simulate.period.find_sample_period,
    "synth.simulate.period.case_stiffness": synth.simulate.period.case_stiffness,
    "synth.emit.period_record.load_sample_period_record": synth.emit.period_record.load_sample_period_record,
    "synth.analysis.guaranteed_bounds": synth.analysis.guaranteed_bounds,
    "synth.analysis.render_report": synth.analysis.render_report,
    "synth.analysis.write_report": synth.analysis.write_report,
    "synth.load_wrapper": synth.load_wrapper,
    # the stage functions, typed
    "synth.law.backstepping.derive": synth.law.backstepping.derive,
    "synth.simulate.run.simulate": synth.simulate.run.simulate,
}
CLASSES = {
    "synth.AgentLaw": synth.AgentLaw,
    "synth.DerivedLaw": synth.DerivedLaw,
    "synth.Design": synth.Design,
    "synth.PlantSpec": synth.PlantSpec,
    "synth.SynthError": synth.SynthError,
    "synth.SpecError": synth.SpecError,
    "synth.SynthRuntimeError": synth.SynthRuntimeError,
    "synth.simulate.SimulationOptions": synth.simulate.SimulationOptions,
}

_ENTRY = re.compile(r"^(\*{0,2}\w+(?:\s*,\s*\*{0,2}\w+)*)\s*(?::|$)")


def section_names(doc: str, section: str) -> list[str] | None:
    """The names documented in a numpydoc ``section``, or None when it is missing."""
    lines = doc.splitlines()
    for k in range(len(lines) - 1):
        if lines[k].strip() == section and re.fullmatch(r"\s*-{3,}\s*", lines[k + 1]):
            base = len(lines[k]) - len(lines[k].lstrip())
            names: list[str] = []
            j = k + 2
            while j < len(lines):
                line = lines[j]
                if j + 1 < len(lines) and line.strip() and re.fullmatch(r"\s*-{3,}\s*", lines[j + 1]):
                    break                                   # the next section's header
                indent = len(line) - len(line.lstrip())
                m = _ENTRY.match(line.strip())
                if line.strip() and indent == base and m:
                    names += [n.strip() for n in m.group(1).split(",")]
                j += 1
            return names
    return None


def _signature_names(func) -> list[str]:
    names = []
    for p in inspect.signature(func).parameters.values():
        if p.name in ("self", "cls"):
            continue
        prefix = {p.VAR_POSITIONAL: "*", p.VAR_KEYWORD: "**"}.get(p.kind, "")
        names.append(prefix + p.name)
    return names


def function_problems(func) -> list[str]:
    """What is missing from ``func``'s docstring: undocumented or stale arguments, no Returns."""
    doc = inspect.getdoc(func) or ""
    want = _signature_names(func)
    have = section_names(doc, "Parameters")
    problems = []
    if want and have is None:
        problems.append("no Parameters section")
    have = have or []
    problems += [f"argument {n} is not documented" for n in want if n not in have]
    problems += [f"{n} is documented but is not an argument" for n in have if n not in want]
    returns = inspect.signature(func).return_annotation
    if returns not in (None, "None", inspect.Signature.empty) and section_names(doc, "Returns") is None:
        problems.append("no Returns section")
    return problems


def class_problems(cls) -> list[str]:
    """Dataclasses: every field under Attributes. Classes with their own __init__: its
    arguments under Parameters in the class docstring."""
    doc = inspect.getdoc(cls) or ""
    problems = []
    if dataclasses.is_dataclass(cls):
        have = section_names(doc, "Attributes")
        if have is None:
            return ["no Attributes section"]
        want = [f.name for f in dataclasses.fields(cls)]
        problems += [f"field {n} is not documented" for n in want if n not in have]
        problems += [f"{n} is documented but is not a field" for n in have if n not in want]
    elif "__init__" in vars(cls):
        want = _signature_names(cls.__init__)
        have = section_names(doc, "Parameters") or []
        problems += [f"argument {n} is not documented" for n in want if n not in have]
        problems += [f"{n} is documented but is not an argument" for n in have if n not in want]
    return problems


@pytest.mark.parametrize("name", sorted(FUNCTIONS))
def test_every_argument_is_documented(name):
    assert function_problems(FUNCTIONS[name]) == [], name


@pytest.mark.parametrize("name", sorted(CLASSES))
def test_every_field_is_documented(name):
    assert class_problems(CLASSES[name]) == [], name


def test_every_export_is_checked():
    checked = {k.rsplit(".", 1)[1] for k in (*FUNCTIONS, *CLASSES) if k.count(".") == 1}
    exported = set(synth.__all__) - {"__version__"}      # a string, not an entry point
    assert exported <= checked, exported - checked


# ----------------------------------------------------------------------------- self-checks

def _dummy_undocumented(plant, order=None, *, force=False, **options) -> None:
    """A dummy with one argument left out and one stale name (it returns nothing).

    Parameters
    ----------
    plant : str
        Documented.
    order : int, optional
        Documented, with a continuation line
        at a deeper indent that names no argument.
    **options
        Documented.
    quiet : bool
        Not an argument any more.
    """


def _dummy_no_returns(a: int) -> int:
    """A dummy that says nothing about what it returns.

    Parameters
    ----------
    a : int
        Documented.
    """
    return a


@dataclasses.dataclass(frozen=True)
class _DummyRecord:
    """A dummy dataclass with a field left out.

    Attributes
    ----------
    kept : int
        Documented.
    """
    kept: int
    forgotten: int


class _DummyError(Exception):
    """A dummy exception whose constructor argument is left out."""

    def __init__(self, message: str, code: int = 0) -> None:
        super().__init__(message)


def test_checker_catches_an_undocumented_argument():
    assert function_problems(_dummy_undocumented) == [
        "argument force is not documented", "quiet is documented but is not an argument"]


def test_checker_catches_a_missing_returns_section():
    assert function_problems(_dummy_no_returns) == ["no Returns section"]


def test_checker_catches_an_undocumented_field():
    assert class_problems(_DummyRecord) == ["field forgotten is not documented"]


def test_checker_catches_an_undocumented_constructor_argument():
    assert class_problems(_DummyError) == ["argument message is not documented",
                                           "argument code is not documented"]


def test_checker_reads_grouped_names():
    doc = "Summary.\n\nParameters\n----------\nrtol, atol : float\n    Tolerances.\n\nReturns\n-------\nint\n"
    assert section_names(doc, "Parameters") == ["rtol", "atol"]
    assert section_names(doc, "Returns") == ["int"]
    assert section_names(doc, "Raises") is None
