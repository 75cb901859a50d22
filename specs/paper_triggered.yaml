# The paper's study (specs/paper.yaml) with event-triggered communication: every agent sends its
# filter states to a neighbour only when what the neighbour holds has drifted past the relative
# rule's level (docs/network.md, section 5). Run it at the safe sample period of case 2:
#   synth simulate --plant specs/paper_triggered.yaml --case case2 --sample-period 3.978e-5
# The summary's network block gives, per edge, the packets sent against the periodic ones.
name: paper_triggered
description: Four second-order agents with unknown, non-identical control directions.
order: 2
leader: sin(t)
performance:
  rho:   {p0: 2.0, pinf: 0.03}      # rho(t)    = 1.97 exp(-t) + 0.03
  beta2: {p0: 2.4, pinf: 0.03}      # beta_2(t) = 2.37 exp(-t) + 0.03
  iota: 1
  lambda: 2
nussbaum: exp(chi**2)*sin(pi*chi/2)
agents:
  - {name: agent1, d: 1, phi: {1: [sin(x1)], 2: [x2]},    c: [1, 1],     gamma: 0.5, filter_c: 4}
  - {name: agent2, d: 1, phi: {1: [sin(x1)], 2: [x2]},    c: [2, 2],     gamma: 0.1, filter_c: 4}
  - {name: agent3, d: 1, phi: {1: [sin(x1)], 2: [x1*x2]}, c: [1.5, 1.5], gamma: 2,   filter_c: 4}
  - {name: agent4, d: 1, phi: {1: [sin(x1)], 2: [x1*x2]}, c: [1.2, 1.2], gamma: 0.5, filter_c: 4}
graph:
  edges:                            # 'to' hears 'from' with weight a_ij
    - {from: agent3, to: agent1, weight: 1}
    - {from: agent3, to: agent2, weight: 1}
    - {from: agent2, to: agent4, weight: 1}
  leader: {agent3: 1}               # b_i
simulation:
  horizon: 20
  agents:
    agent1: {theta: [0.7], x0: [2, 0.6],    yhat0: [1, 0.6]}
    agent2: {theta: [0.8], x0: [1, 0.5],    yhat0: [0.6, 0.4]}
    agent3: {theta: [0.5], x0: [0, -0.5],   yhat0: [0.4, 0.5]}
    agent4: {theta: [0.6], x0: [-0.8, -0.6], yhat0: [0.2, 0.3]}
  network:
    trigger: {rule: relative, sigma: 0.02, floor: 1.0e-4}
  cases:
    case1:
      agent1: -0.5 - 0.1*sin(x1*x2)
      agent2: -0.6 - 0.2*cos(x1*x2)
      agent3: 1 + 0.2*cos(x2**2)
      agent4: 1 + 0.1*sin(x1**2)
    case2:
      agent1: 0.5 + 0.1*sin(x1*x2)
      agent2: 0.6 + 0.2*cos(x1*x2)
      agent3: -1 - 0.2*cos(x2**2)
      agent4: -1 - 0.1*sin(x1**2)
