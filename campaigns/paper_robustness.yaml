# The paper's example (specs/paper.yaml) under random theta, g and initial conditions.
#   synth campaign --plant specs/paper.yaml --config campaigns/paper_robustness.yaml
samples: 200
seed: 2024
horizon: 1.0
backend: c
# A sample whose chi settles on a wrong-sign lobe of exp(chi^2) sin(pi chi/2) grows so stiff that
# 2 s took 706 s and 50000 solver steps; cap it: past 5000 steps the sample fails ("step limit").
max_steps: 5000
draws:
  theta: {dist: uniform, spread: 0.3}                           # each theta within +-30% of the spec's
  g: {family: scale, low: 0.5, high: 1.5, both_signs: true}    # |g| scaled x0.5..1.5, either sign
  initial: {fraction: 0.5}                                      # inside half of each initial funnel
