"""The co-simulation FMUs of a package, one per agent (``synth --plant P --fmu [--fmi 3|2]``).

An agent's FMU wraps the package's own generated ``<P>_<agent>_step()``: its inputs are the
measured plant state, the in-neighbours' filter states and, under ``leader: input``, the
reference; its outputs u, the controller state and the status; the sample period is its fixed
step. :mod:`.model` lays out the variables, :mod:`.render` renders the text files from
templates/fmu/, :mod:`.build` compiles the binary and zips the archive deterministically, and
:mod:`.package` holds what composes. ``synth fmu-test`` (:mod:`synth.fmu`) runs them.
"""
