"""The JSON Schema of ``simulation.network``, by its old place (:mod:`synth.spec.network_schema`)."""

from __future__ import annotations

from synth.spec.network_schema import network_schema

__all__ = ["network_schema"]
