# Two second-order agents (agent1 pinned, agent2 hears agent1) with nominal known gains and a
# short horizon: the spec tests/test_composition.py walks the composition matrix on (it sets
# `law:`, `leader:`, `u_max:` and `simulation.network` in turn). Small, so every cell stays fast.
name: comp
order: 2
leader: sin(t)
performance:
  rho:   {p0: 3.0, pinf: 0.05}
  beta2: {p0: 2.5, pinf: 0.05}
  iota: 1
  lambda: 2
agents:
  - {name: agent1, d: 1, phi: {1: [sin(x1)], 2: [x2]}, c: [1, 1.5], gamma: 0.5, filter_c: 3, gain: 1}
  - {name: agent2, d: 1, phi: {1: [sin(x1)], 2: [x1*x2]}, c: [1.2, 1], gamma: 0.5, filter_c: 3, gain: 1.2}
graph:
  edges:
    - {from: agent1, to: agent2, weight: 1}
  leader: {agent1: 1}
simulation:
  horizon: 0.5
  agents:
    agent1: {theta: [0.7], x0: [0.5, 0.2], yhat0: [0, 1]}
    agent2: {theta: [0.8], x0: [0.3, -0.2], yhat0: [0, 1]}
  cases:
    nominal:
      agent1: 1
      agent2: 1.2
