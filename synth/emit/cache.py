"""A cache of generated packages, keyed by the bytes synth would write.

The simulator and ``synth eval --backend c`` both need the generated C of a design, built
and importable. The folder name carries a hash of the rendered files (:func:`synth.emit.render`),
so any change to the spec, the derivation or the templates gives a new folder: a stale
package is never reused. The root is ``$SYNTH_CACHE`` or ``<tmp>/synth-cache-<uid>``.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from pathlib import Path
from types import ModuleType

from synth.emit.backends.python.loader import load_wrapper
from synth.emit.package import render, write_package
from synth.law.backstepping import DerivedLaw


def cache_root() -> Path:
    env = os.environ.get("SYNTH_CACHE")
    if env:
        return Path(env)
    uid = os.getuid() if hasattr(os, "getuid") else "user"
    return Path(tempfile.gettempdir()) / f"synth-cache-{uid}"


def cached_folder(law: DerivedLaw, precision: str = "double") -> Path:
    """The folder holding the generated package of ``law`` (written if missing)."""
    design = law.design
    package = render(law, precision)
    h = hashlib.sha256()
    for name in sorted(package.files):
        h.update(name.encode() + b"\0" + package.files[name].encode() + b"\0")
    folder = cache_root() / f"{design.name}-n{design.n}-{precision}-{h.hexdigest()[:16]}"
    if not (folder / "manifest.json").exists():
        folder.parent.mkdir(parents=True, exist_ok=True)
        # The wrapper's own `make` build follows; no separate compile check needed.
        write_package(package, folder, force=True, compile_check=False)
    return folder


def cached_wrapper(law: DerivedLaw, precision: str = "double") -> ModuleType:
    """The generated wrapper module of ``law``, with its library built."""
    module = load_wrapper(cached_folder(law, precision))
    module.build()
    return module
