"""Agents as processes: node programs over Eclipse Cyclone DDS, and ``synth deploy-test``.

:mod:`synth.emit.nodes` renders one node program per agent (``<P>_<agent>_node.c``) and their shared
runtime beside a generated package (``synth --plant P --node dds``); :mod:`.plant` prints the
plant process of a simulation case; :mod:`.deploy` builds and starts them all on the loopback
interface and compares them with the host's sampled run.
"""

from __future__ import annotations

from synth.emit.nodes import NODE_KINDS, check_node_kind, node_files

__all__ = ["NODE_KINDS", "check_node_kind", "node_files"]
