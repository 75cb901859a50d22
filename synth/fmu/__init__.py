"""``synth fmu-test``: the closed loop with every agent as its FMU (:mod:`synth.emit.fmu`) under
fmpy, compared with the host's sampled run (:mod:`synth.fmu.run`)."""
