# The delay margin (issue 11): for each law and control period, a constant
# transport delay on the feedback (/joint_states -> controller), from none to
# 10 ms.  A message stamped t_j reaches the controller at t_j + d, so the
# controller acts on the sample ceil(d / T_s) periods old.
#   delayed-arm sweep config/sweeps/network_delay.yaml --out runs/sweeps/network_delay
#   delayed-arm delay-map runs/sweeps/network_delay/results.csv
base: ../paper.yaml
duration: 5.0
grid:
  controller.law: [adaptive_nn, pd_gravity, computed_torque]
  /**.control_period: [0.0001, 0.0002, 0.0005, 0.001]
  feedback_delay.model: [constant]
  feedback_delay.delay: [0.0, 0.0001, 0.0002, 0.0003, 0.0004, 0.0005, 0.0006, 0.0008,
                         0.001, 0.0015, 0.002, 0.003, 0.005, 0.01]
