# Monte Carlo over the disturbance p_i = offset_i + amplitude_i sin(frequency_i t + phase_i):
# 100 disturbances drawn uniformly (seed 1, so every run draws the same ones),
# each run with the paper's controller.
#   delayed-arm sweep config/sweeps/disturbance_monte_carlo.yaml
base: ../paper.yaml
duration: 10.0
random:
  count: 100
  seed: 1
  uniform:
    plant.disturbance.amplitude: [[0.0, 0.0], [1.5, 3.0]]
    plant.disturbance.frequency: [[0.5, 0.5], [3.0, 3.0]]
    plant.disturbance.offset: [[-2.0, -1.0], [2.0, 1.0]]
