# Three third-order agents on a cycle (agent1 -> agent2 -> agent3 -> agent1), agent1 pinned,
# with nominal known gains: the spec the law families are held against (tests/test_families_n3.py
# sets `law:` to each family in turn).
name: fam3
order: 3
leader: sin(t)
law: tuning-functions
performance:
  rho:   {p0: 3.0, pinf: 0.05}
  beta2: {p0: 2.5, pinf: 0.05}
  iota: 1
  lambda: 2
agents:
  - {name: agent1, d: 1, phi: {1: [sin(x1)], 2: [x2], 3: [x1*x3]}, c: [1, 1.5, 2], gamma: 0.5,
     filter_c: 3, gain: 1 + 0.2*cos(x1*x2)}
  - {name: agent2, d: 2, phi: {1: [sin(x1), x1], 2: [x2, cos(x1)], 3: [x3, x2*x1]}, c: [1.2, 1, 0.8],
     gamma: [[0.5, 0.1], [0.1, 0.3]], filter_c: 3, gain: -0.8 - 0.1*sin(x3 + t)}
  - {name: agent3, d: 1, phi: {1: [x1**2], 2: [x1*x2], 3: [sin(x3)]}, c: 1, gamma: 2, filter_c: 3,
     gain: 2 + exp(-t)*x1**2}
graph:
  edges:
    - {from: agent1, to: agent2, weight: 1}
    - {from: agent2, to: agent3, weight: 0.7}
    - {from: agent3, to: agent1, weight: 1.3}
  leader: {agent1: 1}
simulation:
  horizon: 5
  agents:
    agent1: {theta: [0.7], x0: [0.5, 0.2, 0.0], yhat0: [0, 1, 0]}
    agent2: {theta: [0.8, -0.3], x0: [0.3, -0.2, 0.1], yhat0: [0, 1, 0]}
    agent3: {theta: [0.5], x0: [-0.4, 0.1, 0.0], yhat0: [0, 1, 0]}
  cases:
    nominal:
      agent1: 1 + 0.2*cos(x1*x2)
      agent2: -0.8 - 0.1*sin(x3 + t)
      agent3: 2 + exp(-t)*x1**2
