# A counterexample to eq. (7) as printed (issue 9): five second-order agents, a directed cycle
# among the followers (agent2 -> agent3 -> agent4 -> agent2), non-unit weights and two pinned
# agents (agent1, agent5). The proof's filter nu = -(c/rho) M O (the default) keeps every
# |zbar|/rho below 1; with 'filter_law: printed' (nu = -(c/rho) O/M) the filter of a follower
# on the cycle leaves its funnel in finite time. tests/test_filter_law.py checks both.
# Every filter starts at most 0.55 of the way to its funnel edge.
name: counterexample_filter
description: Five agents, a weighted cycle among the followers and two pinned agents.
order: 2
leader: sin(t)
performance:
  rho:   {p0: 5.0, pinf: 0.05}
  beta2: {p0: 3.0, pinf: 0.05}
  iota: 1
  lambda: 2
agents:
  - {name: agent1, d: 1, phi: {1: [sin(x1)], 2: [x2]}, c: [1, 1], gamma: 0.5, filter_c: 1}
  - {name: agent2, d: 1, phi: {1: [sin(x1)], 2: [x2]}, c: [1, 1], gamma: 0.5, filter_c: 1}
  - {name: agent3, d: 1, phi: {1: [sin(x1)], 2: [x2]}, c: [1, 1], gamma: 0.5, filter_c: 1}
  - {name: agent4, d: 1, phi: {1: [sin(x1)], 2: [x2]}, c: [1, 1], gamma: 0.5, filter_c: 1}
  - {name: agent5, d: 1, phi: {1: [sin(x1)], 2: [x2]}, c: [1, 1], gamma: 0.5, filter_c: 1}
graph:
  edges:                            # 'to' hears 'from' with weight a_ij
    - {from: agent1, to: agent2, weight: 0.5}
    - {from: agent2, to: agent3, weight: 2.5}
    - {from: agent3, to: agent4, weight: 3}
    - {from: agent4, to: agent2, weight: 2}
    - {from: agent5, to: agent4, weight: 0.8}
  leader: {agent1: 1.5, agent5: 0.7}
simulation:
  horizon: 10
  agents:
    agent1: {theta: [0.5], x0: [0.1, 0.9],  yhat0: [0.1, 0.9]}
    agent2: {theta: [0.5], x0: [0.5, 0.2],  yhat0: [0.5, 0.2]}
    agent3: {theta: [0.5], x0: [0.2, -0.3], yhat0: [0.2, -0.3]}
    agent4: {theta: [0.5], x0: [0.4, 0.1],  yhat0: [0.4, 0.1]}
    agent5: {theta: [0.5], x0: [-0.1, 1.2], yhat0: [-0.1, 1.2]}
  cases:
    case1:
      agent1: 1
      agent2: 1
      agent3: 1
      agent4: 1
      agent5: 1
