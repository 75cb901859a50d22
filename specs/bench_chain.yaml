# One agent pinned to the leader, written for any order: pass --order N.
# phi_1 = [sin(x1), x1^2], phi_k = [x_k x1, x_k^2] for k >= 2.
name: bench_chain
description: A single chain plant for benchmarking the derivation at any order.
leader: sin(t)
performance:
  rho:   {p0: 2.0, pinf: 0.03}
  beta2: {p0: 2.4, pinf: 0.03}
  iota: 1
  lambda: 2
agents:
  - name: chain
    d: 2
    phi:
      1: [sin(x1), x1**2]
      k: ["x[k]*x1", "x[k]**2"]     # quoted: brackets are YAML syntax
    c: 1
    gamma: [1, 1]
    filter_c: 4
graph:
  leader: {chain: 1}
