"""What a code-generation backend is (the protocol every folder in :mod:`synth.emit.backends`
implements): a name, which is also its template folder ``templates/<name>/``, and the
files it renders from the C API model."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol


@dataclass(frozen=True)
class FileSpec:
    """One output file: its name in the package, its template, and extra template context."""
    name: str
    template: str
    context: Mapping[str, Any] = field(default_factory=dict)


class Backend(Protocol):
    name: str

    def files(self, model: Any) -> list[FileSpec]:
        """The files to render from ``model`` (a :class:`synth.emit.backends.c.api.ApiModel`;
        typed loosely so that this protocol imports no backend)."""
