# The paper's scenario under the sliding-mode law:
#   delayed-arm run --config examples/sliding_mode/params.yaml --out runs/sliding_mode
controller:
  ros__parameters:
    law: sliding_mode
    sliding_mode:
      lam: [19.0, 19.0]
      kd: [99.5, 74.5]
      k: [5.0, 5.0]
      phi: [0.05, 0.05]
