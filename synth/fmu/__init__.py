"""FMI co-simulation FMUs, one per agent (``synth --plant P --fmu [--fmi 3|2]``), and
``synth fmu-test``, which runs the closed loop with every agent as its FMU under fmpy.

An agent's FMU wraps the package's own generated ``<P>_<agent>_step()``: its inputs are the
measured plant state, the in-neighbours' filter states and, under ``leader: input``, the
reference; its outputs u, the controller state and the status; the sample period is its fixed
step. :mod:`synth.fmu.model` lays out the variables, :mod:`synth.fmu.render` renders the text
files, :mod:`synth.fmu.build` compiles the binary and zips the archive deterministically.
"""
