# Firmware at sample period Ts against the final tracking-funnel width beta2.pinf, on the
# paper's example (specs/paper.yaml) with the proof's filter: the hold-rate map
# (hold_rate_map.png) is the region in which firmware sampling at Ts keeps the funnels.
#   synth campaign --plant specs/paper.yaml --config campaigns/paper_ts_sweep.yaml
#
# Case 2 only. With the proof's filter case 1's Nussbaum gain swings |u| up to ~3.5e10 near
# t = 0.8 s (a closed-loop eigenvalue of ~1.07e9 1/s): no sample period a firmware can run
# follows it, so every case-1 sample would fail in every cell for the same reason and the map
# would show which case was drawn, not where Ts and beta2.pinf meet. Case 2 holds in sampled
# mode at Ts ~ 4e-5 s over the spec's 20 s and up to ~2.5e-3 s over the first 2 s; this study
# is that first 2 s (the transient, where the funnels are widest and the drawn theta, g and
# initial conditions matter most; a 20-s horizon at Ts <= 1e-4 s would cost ~10^5 periods per
# sample). The Ts grid brackets the 2 s boundary: 0.25 ms to 4 ms, doubling.
samples: 8
seed: 7
horizon: 2.0
backend: c
cases: [case2]
draws:
  theta: {dist: uniform, spread: 0.2}
  g: {family: scale, low: 0.8, high: 1.2}
  initial: {fraction: 0.5}
sweep:
  mode: grid
  parameters:
    sample_period: [0.00025, 0.0005, 0.001, 0.002, 0.004]
    beta2.pinf: [0.01, 0.03, 0.1, 0.3]
