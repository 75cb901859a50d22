"""Stage 3, emit: render a derived law into a package (C, header, wrapper, Makefile) and write
it atomically (:mod:`synth.emit.package`); build it (:mod:`synth.emit.build`); keep built
packages in a trusted cache (:mod:`synth.emit.cache`). Each target is a backend folder under
:mod:`synth.emit.backends`."""

from synth.emit.package import GenerationResult, RenderedPackage, generate, render, write_package

__all__ = ["GenerationResult", "RenderedPackage", "generate", "render", "write_package"]
