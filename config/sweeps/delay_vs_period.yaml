# How much delay, and how coarse a sampling, does the paper's controller take?
# The delay amplitudes of ϑ_i = clamp(amplitude_i sin(frequency_i t + phase_i), 0, 1.5 s)
# (the paper's are [1.5, 0.7]; at [3.0, 1.4] ϑ_1 sits at its 1.5 s clamp for
# longer) against the control period T_s (docs/MODEL.md: at the paper's delay
# 0.4 ms holds and 0.5 ms diverges).
#   delayed-arm sweep config/sweeps/delay_vs_period.yaml
base: ../paper.yaml
duration: 10.0
grid:
  plant.delay.amplitude: [[0.0, 0.0], [0.75, 0.35], [1.5, 0.7], [3.0, 1.4]]
  /**.control_period: [0.0001, 0.0002, 0.0003, 0.0004, 0.00045, 0.0005]
