# How small can k3 be, and does a larger RBF network make up for it?
# k3 (eq. 21; k2 stays at the paper's 37) against the number of RBF nodes per
# network (reading 7: centres linspace(-2, 2, nodes), width 2).
#   delayed-arm sweep config/sweeps/k3_vs_nn.yaml
base: ../paper.yaml
duration: 10.0
grid:
  controller.k3: [[5.0, 5.0], [10.0, 10.0], [20.0, 20.0], [37.0, 37.0], [60.0, 60.0]]
  controller.nn.nodes: [5, 10, 20, 40]
