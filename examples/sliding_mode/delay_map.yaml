# A reduced network-delay map (config/sweeps/network_delay.yaml has the full
# grid): the largest constant feedback delay each law survives.
#   delayed-arm sweep examples/sliding_mode/delay_map.yaml --out runs/sweeps/laws_delay
#   delayed-arm delay-map runs/sweeps/laws_delay/results.csv
base: params.yaml
duration: 5.0
grid:
  controller.law: [adaptive_nn, pd_gravity, computed_torque, sliding_mode]
  /**.control_period: [0.0002, 0.001]
  feedback_delay.model: [constant]
  feedback_delay.delay: [0.0, 0.0002, 0.0005, 0.001, 0.002, 0.005]
