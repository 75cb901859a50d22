"""One error hierarchy for synth.

Every error a user can cause derives from :class:`SynthError`; the CLI maps it to
exit code 2 with a one-line message. Subclasses also derive from the builtin they
resemble so that callers may catch them either way.
"""

from __future__ import annotations


class SynthError(Exception):
    """Base class of every error synth reports to a user."""


class SpecError(SynthError, ValueError):
    """A plant spec is malformed or describes a design the paper does not cover.

    The message names the file, the field (with its YAML line where known) and
    what to change.

    Parameters
    ----------
    message : str
        What is wrong and what to change.
    path : str, optional
        The spec file.
    field : str, optional
        The field, for example ``performance.lambda`` or ``--order``.
    line : int, optional
        The YAML line of the field.
    """

    def __init__(self, message: str, *, path: str | None = None, field: str | None = None,
                 line: int | None = None) -> None:
        self.path = path
        self.field = field
        self.line = line
        self.reason = message
        where = []
        if path:
            where.append(str(path) + (f":{line}" if line else ""))
        if field:
            where.append(f"field '{field}'")
        prefix = ", ".join(where)
        super().__init__(f"{prefix}: {message}" if prefix else message)


class ExpressionError(SpecError):
    """An expression string in a spec is outside the whitelisted grammar."""


class GenerationError(SynthError, RuntimeError):
    """Code generation or the build of generated code failed."""


class OutputError(SynthError, OSError):
    """The output folder cannot be written safely (for example, it holds foreign files)."""


class SimulationError(SynthError, RuntimeError):
    """A closed-loop simulation failed: solver breakdown, non-finite state or a funnel left."""


class SynthRuntimeError(SynthError, RuntimeError):
    """A generated entry point returned a non-OK status code.

    Parameters
    ----------
    message : str
        Which entry point failed, and why.
    status : int, optional
        The status code the C returned.
    status_name : str, optional
        Its name, for example ``performance_violated``.
    """

    def __init__(self, message: str, status: int = 0, status_name: str = "") -> None:
        self.status = status
        self.status_name = status_name
        super().__init__(message)


class BudgetError(SpecError):
    """A design is predicted to be too large to derive and compile (see synth.law.budget)."""
