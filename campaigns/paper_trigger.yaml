# Event-triggered sending on the paper's case 2 (specs/paper_triggered.yaml: a relative trigger,
# sigma 0.02 and floor 1e-4, on every agent edge) at its safe sample period, Ts = 3.978e-5 s: a map
# of the trigger's sigma by its dwell (the minimum time between two packets of an edge), each swept
# value written over every triggered edge (the floor stays the spec's). Each sample draws theta
# within 10 % and g within 10 %.
#   synth campaign --plant specs/paper_triggered.yaml --config campaigns/paper_trigger.yaml
# A trigger alone runs in the compiled sampled loop (about 6 s of wall time for one sample's 20 s
# here). packets_map.png is the packets saved against held per cell, packets.md its table
# (docs/network.md, section 6, gives the figures).
samples: 1
seed: 28
horizon: 20.0
backend: c
cases: [case2]
draws:
  sample_period: 3.978e-5
  theta: {dist: uniform, spread: 0.1}
  g: {family: scale, low: 0.9, high: 1.1}
sweep:
  mode: grid
  parameters:
    network.trigger.sigma: [0.02, 0.1, 0.5]
    network.trigger.dwell: [0, 4.0e-4, 2.0e-3]
