"""Names a spec may not give its plant or agents, because of the files synth writes.

The plant name P names the generated files (``P.c``, ``P.h``, ``P.py``, ``build/libP.so``)
beside a fixed ``Makefile`` and ``manifest.json``, and the wrapper is imported as the
Python module ``P``. So a name is refused when

* it equals (ignoring case, for case-insensitive file systems) a file or folder that
  synth or make puts in the output folder, or a name make treats specially:
  ``Makefile.c`` would let make's built-in ``%: %.c`` rule rebuild and so destroy the
  generated Makefile;
* it is a Python module that ``import P`` would find instead of the wrapper, or that
  the wrapper would shadow for every script run in the folder (``os``, ``ctypes``,
  ``numpy``, ``test``, ...);
* it is a keyword of a later C standard, so the header stays usable from C11/C23.

Refusing is chosen over renaming the files: the file names are the documented
interface of the package (``#include "P.h"``, ``import P``) and stay predictable.
The generated Makefile also disables make's built-in rules, so no name can reach them.
"""

from __future__ import annotations

import sys

# What the output folder holds besides P.*: see synth.emit.render and BUILD_DIRS.
_FOLDER_NAMES = frozenset({"makefile", "gnumakefile", "manifest", "build"})
# Targets of the generated Makefile and the targets make users expect to be commands.
_MAKE_TARGETS = frozenset({"all", "shared", "static", "clean", "install", "check", "distclean"})
# Modules the wrapper, the tests and the tools import, and the hooks Python imports by itself.
_PY_EXTRA = frozenset({"numpy", "synth", "casadi", "sympy", "scipy", "yaml", "jinja2", "matplotlib",
                       "pytest", "hypothesis", "tqdm", "test", "tests", "conftest", "setup",
                       "sitecustomize", "usercustomize"})
_PY_MODULES = frozenset(sys.stdlib_module_names) | frozenset(sys.builtin_module_names) | _PY_EXTRA
# C11 and C23 keywords that C99 does not reserve (the C99 ones are refused by synth.spec).
_C_LATER_KEYWORDS = frozenset({"alignas", "alignof", "bool", "constexpr", "false", "nullptr",
                               "static_assert", "thread_local", "true", "typeof", "typeof_unqual"})


# Names synth gives its own parts beside the agents': the plant process and its topics
# ("P_plant_<agent>"), the DDS node files ("P_node.h", "P_node_common.c", "P_<agent>_node.c")
# and their C types, and the reference of a network ("leader->agent"). An agent named like one
# of them would share a topic, overwrite a file or make an edge ambiguous.
_AGENT_RESERVED = frozenset({"plant", "leader", "node", "node_common", "msg", "inbox"})
_AGENT_RESERVED_PREFIXES = ("plant_", "node_")
_AGENT_RESERVED_SUFFIXES = ("_node",)


def _agent_collision(name: str) -> str | None:
    low = name.lower()
    if (low in _AGENT_RESERVED or low.startswith(_AGENT_RESERVED_PREFIXES)
            or low.endswith(_AGENT_RESERVED_SUFFIXES)):
        return (f"{name!r} collides with a name synth gives its own parts (the plant process and its topics "
                "plant_<agent>, the DDS node files node*, <agent>_node, the network's leader)")
    return None


def collision(name: str, *, plant: bool) -> str | None:
    """Why ``name`` may not be used, or None. ``plant`` is False for an agent name: it only
    follows ``P_`` today, but is kept clear of the package's own file names in case a
    layout gives agents files of their own."""
    low = name.lower()
    if low in _FOLDER_NAMES or (plant and low in _MAKE_TARGETS):
        return (f"{name!r} collides with a file, folder or make target of the generated package "
                "(Makefile, manifest.json, build/, make all/clean/...)")
    if not plant:
        return _agent_collision(name)
    if name in _PY_MODULES:
        return (f"{name!r} is a Python module name, so 'import {name}' would not load the generated "
                f"wrapper {name}.py (or the wrapper would hide that module)")
    if name in _C_LATER_KEYWORDS:
        return f"{name!r} is a keyword of C11/C23"
    return None
