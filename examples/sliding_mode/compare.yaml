# The sliding-mode law beside the paper's law and both baselines, on the
# paper's scenario (20 s):
#   delayed-arm sweep examples/sliding_mode/compare.yaml --out runs/sweeps/laws
base: params.yaml
duration: 20.0
grid:
  controller.law: [adaptive_nn, pd_gravity, computed_torque, sliding_mode]
