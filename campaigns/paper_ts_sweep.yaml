# Firmware at sample period Ts against the final tracking-funnel width beta2.pinf, on the
# paper's example (specs/paper.yaml): the hold-rate map (hold_rate_map.png) is the region in
# which firmware sampling at Ts keeps the funnels.
#   synth campaign --plant specs/paper.yaml --config campaigns/paper_ts_sweep.yaml
samples: 8
seed: 7
horizon: 2.0
backend: c
draws:
  theta: {dist: uniform, spread: 0.2}
  g: {family: scale, low: 0.8, high: 1.2}
  initial: {fraction: 0.5}
sweep:
  mode: grid
  parameters:
    sample_period: [0.0005, 0.001, 0.002, 0.005]
    beta2.pinf: [0.01, 0.03, 0.1, 0.3]
