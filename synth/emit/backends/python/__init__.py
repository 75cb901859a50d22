"""The Python backend: the generated ctypes wrapper (templates/python/wrapper.py.j2), and
:mod:`.loader`, which imports a generated wrapper from its folder."""

from __future__ import annotations

from synth.emit.backend import FileSpec
from synth.emit.backends.c.api import ApiModel


class PythonBackend:
    name = "python"

    def files(self, model: ApiModel) -> list[FileSpec]:
        return [FileSpec(f"{model.prefix}.py", "python/wrapper.py.j2")]


BACKEND = PythonBackend()
