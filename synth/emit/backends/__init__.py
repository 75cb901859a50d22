"""Code-generation backends: one folder each, found by name (SymForce's ``backends/<lang>/``).

A backend is a package ``synth.emit.backends.<name>`` that exposes ``BACKEND``, an object of
the :class:`synth.emit.backend.Backend` protocol. :func:`registered` imports every such
package, so a new target is a new folder here plus ``templates/<name>/``, with no edit to
:func:`synth.emit.package.render`.
"""

from __future__ import annotations

import importlib
import pkgutil
from typing import Any


def registered() -> tuple[Any, ...]:
    """Every backend's ``BACKEND``, in name order (so the output is deterministic)."""
    found = []
    for info in sorted(pkgutil.iter_modules(__path__), key=lambda m: m.name):
        module = importlib.import_module(f"{__name__}.{info.name}")
        backend = getattr(module, "BACKEND", None)
        if backend is not None:
            found.append(backend)
    return tuple(found)
