# The paper's example (specs/paper.yaml) under random theta, g and initial conditions.
#   synth campaign --plant specs/paper.yaml --config campaigns/paper_robustness.yaml
samples: 200
seed: 2024
horizon: 2.0              # the funnels have narrowed to within 14% of their final width by t = 2 s
backend: c
draws:
  theta: {dist: uniform, spread: 0.3}                           # each theta within +-30% of the spec's
  g: {family: scale, low: 0.5, high: 1.5, both_signs: true}    # |g| scaled x0.5..1.5, either sign
  initial: {fraction: 0.5}                                      # inside half of each initial funnel
