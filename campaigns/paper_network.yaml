# The network between the paper's agents: a map of delay by loss for case 2 at its safe sample
# period (specs/paper.yaml, Ts = 3.978e-5 s, the largest that `synth sample-period` confirms
# for case 2 over the spec's 20 s). Every edge of the graph (agent3 -> agent1, agent3 -> agent2,
# agent2 -> agent4) gets the cell's fixed delay and independent loss probability; each sample
# draws its own packet losses (its own network seed), theta within 10 % and g within 10 %.
#   synth campaign --plant specs/paper.yaml --config campaigns/paper_network.yaml
# The paper's theory says nothing about delay or loss (its filter is continuous-time): this map
# is a measurement. hold_rate_map.png is the hold rate per cell (docs/network.md).
samples: 2
seed: 11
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
    network.delay: [0.0, 1.0e-3, 1.0e-2, 3.0e-2, 1.0e-1]
    network.loss: [0.0, 0.5, 0.9, 0.95]
