# Every node's parameters: one table per section of a ROS 2 parameter file
# (the keys of its ros__parameters, dotted for nested ones).  core/params.py
# makes of it the checks, the typed configs, the ROS descriptors, the tables of
# README.md and docs/INTERFACES.md, and config/paper.yaml.
#
#   name: {type, default, text, unit, bounds, choices, pattern, live, ros, paper}
#
# type: float, int, bool, str, pair (2 floats, [joint 1, joint 2]) or strings
# (a list of strings).  bounds: "> 0", ">= 0 and <= 1" (each of a pair's two).
# choices: what a str may be.  pattern: [regular expression a str matches
# whole, the same in words].  live: a running node takes a new value;
# otherwise read-only once started.  ros: rclpy's own parameter.  paper: the
# paper's symbol, not a project addition.  The relay node `delay` reads its
# table under the sections feedback_delay and command_delay.

/**:
  control_period: {type: float, default: 0.0002, bounds: "> 0 and <= 1", unit: s, paper: true, text: "T_s, the control sample period (zero-order hold; reading 9)"}
  expected_recorders: {type: int, default: 0, bounds: ">= 0 and <= 100", text: "recorders each publisher waits for before its first message"}
  run_id: {type: str, default: "", pattern: ["[A-Za-z0-9_.-]{0,64}", "up to 64 of A-Z a-z 0-9 _ . -"], text: "the run's id in every loop message's header.frame_id; a node takes only messages that carry it (empty: every message, a node started alone)"}
  use_sim_time: {type: bool, default: false, ros: true, live: true, text: "rclpy's own: the node's ROS clock follows /clock"}

plant:
  link_mass: {type: pair, default: [1.0, 0.7], bounds: "> 0", unit: kg, paper: true, text: "m_a, m_b, eq. (67)"}
  link_length: {type: pair, default: [0.36, 0.32], bounds: "> 0", unit: m, paper: true, text: "L_a, L_b"}
  link_com: {type: pair, default: [0.18, 0.16], bounds: "> 0", unit: m, paper: true, text: "L_ca, L_cb, joint to centre of mass (L_a/2, L_b/2)"}
  link_inertia: {type: pair, default: [0.05612, 0.01978], bounds: "> 0", unit: kg m^2, paper: true, text: "I_a, I_b"}
  gravity: {type: float, default: 9.81, unit: m/s^2, paper: true, text: "g in G(q), eq. (68)"}
  initial_position: {type: pair, default: [0.0, 0.0], unit: rad, paper: true, text: "q(0)"}
  initial_velocity: {type: pair, default: [0.0, 0.0], unit: rad/s, paper: true, text: "q̇(0)"}
  delay_term: {type: str, default: paper, choices: [paper, none], text: "paper: T(q_d) of eq. (72); none: T = 0"}
  delay.amplitude: {type: pair, default: [1.5, 0.7], unit: s, paper: true, text: "ϑ_i = clamp(offset + amplitude sin(frequency t + phase), 0, max), reading 1; paper: 1.5 sin(0.8 t), 0.7 cos(1.2 t)"}
  delay.frequency: {type: pair, default: [0.8, 1.2], unit: rad/s, paper: true, text: "ϑ_i frequency"}
  delay.phase: {type: pair, default: [0.0, 1.5707963267948966], unit: rad, paper: true, text: "ϑ_i phase (cos = sin(. + π/2))"}
  delay.offset: {type: pair, default: [0.0, 0.0], unit: s, paper: true, text: "ϑ_i offset"}
  delay.max: {type: float, default: 1.5, bounds: ">= 0", unit: s, text: "ϑ_max, the clamp of reading 1"}
  disturbance.amplitude: {type: pair, default: [0.5, 1.5], unit: N m, paper: true, text: "p_i = offset + amplitude sin(frequency t + phase) in eq. (67); paper: 0.5 sin t + 1.5, 1.5 cos t + 0.5"}
  disturbance.frequency: {type: pair, default: [1.0, 1.0], unit: rad/s, paper: true, text: "p_i frequency"}
  disturbance.phase: {type: pair, default: [0.0, 1.5707963267948966], unit: rad, paper: true, text: "p_i phase"}
  disturbance.offset: {type: pair, default: [1.5, 0.5], unit: N m, paper: true, text: "p_i offset"}
  lockstep: {type: bool, default: true, text: "step only on the command stamped t_k"}
  substeps: {type: int, default: 1, bounds: ">= 1 and <= 1000", text: "RK4 steps per control period"}
  duration: {type: float, default: 0.0, bounds: ">= 0 and <= 1e7", unit: s, text: "simulated time, then stop; 0: until stopped"}
  effort_limit: {type: pair, default: [0.0, 0.0], bounds: ">= 0", unit: N m, text: "|u_i| clamp; 0: none (the paper's)"}
  max_speed: {type: float, default: 500.0, bounds: "> 0", unit: rad/s, text: "divergence guard on |q̇_i|"}
  clock_rate: {type: float, default: 1000.0, bounds: ">= 1 and <= 1e9", unit: Hz, text: "/clock messages per simulated second"}
  clock_readers: {type: int, default: 1, bounds: ">= 0 and <= 100", text: "lockstep: /clock readers awaited before the first sample, besides expected_recorders (the reference; 0 for a loop without one)"}
  command_timeout: {type: float, default: 2.0, bounds: "> 0 and <= 1e6", unit: s, text: "wall time without the awaited command: warn"}
  command_timeout_limit: {type: float, default: 30.0, bounds: "> 0 and <= 1e6", unit: s, text: "wall time without it: stop with an error"}

reference:
  amplitude: {type: pair, default: [1.5, 1.5], unit: rad, paper: true, text: "y_r,i = offset + amplitude sin(frequency t + phase), assumption 1; paper: 1.5 sin t, 1.5 cos t"}
  frequency: {type: pair, default: [1.0, 1.0], unit: rad/s, paper: true, text: "y_r,i frequency"}
  phase: {type: pair, default: [0.0, 1.5707963267948966], unit: rad, paper: true, text: "y_r,i phase"}
  offset: {type: pair, default: [0.0, 0.0], unit: rad, paper: true, text: "y_r,i offset"}
  preview_points: {type: int, default: 100, bounds: ">= 1 and <= 200000", text: "points per /reference message, T_s apart"}
  lookahead: {type: float, default: 0.05, bounds: "> 0 and <= 1e6", unit: s, text: "simulated time published ahead of /clock, at most 200,000 control periods"}

controller:
  k1: {type: pair, default: [19.0, 19.0], bounds: "> 0", live: true, paper: true, text: "k_1, virtual control s_2^0, eq. (10)"}
  k2: {type: pair, default: [37.0, 37.0], bounds: "> 0", live: true, paper: true, text: "k_2, compensating signal r_2, eq. (15); not given, k_2 = k_3 (reading 6)"}
  k3: {type: pair, default: [37.0, 37.0], bounds: "> 0", live: true, paper: true, text: "k_3, control u, eq. (30)"}
  eta: {type: pair, default: [0.01, 0.02], bounds: "> 0", live: true, paper: true, text: "η, control u, eq. (30)"}
  rho: {type: float, default: 0.02, bounds: "> 0", live: true, paper: true, text: "ϱ, control u, eq. (30)"}
  sigma: {type: pair, default: [0.005, 0.001], bounds: "> 0", live: true, paper: true, text: "σ_i, leakage of the adaptation, eq. (32)"}
  beta: {type: float, default: 10.0, bounds: "> 0", live: true, paper: true, text: "β, adaptation, eq. (32)"}
  gamma: {type: pair, default: [0.5, 0.3], bounds: "> 0", live: true, paper: true, text: "γ_i in Γ_i = γ_i I, adaptation, eq. (32)"}
  filter.a: {type: float, default: 0.001, bounds: "> 0", paper: true, text: "a in F(t) = a e^(-ω t) + c of the command filter F(t) ṡ_2 + s_2 = s_2^0, eq. (76)"}
  filter.omega: {type: float, default: 0.001, bounds: "> 0", unit: 1/s, paper: true, text: "ω in F(t), eq. (76)"}
  filter.c: {type: float, default: 0.001, bounds: "> 0", paper: true, text: "c in F(t), eq. (76)"}
  nn.nodes: {type: int, default: 20, bounds: ">= 1 and <= 10000", paper: true, text: "l, RBF nodes per joint"}
  nn.center_min: {type: float, default: -2.0, text: "first RBF centre (reading 7)"}
  nn.center_max: {type: float, default: 2.0, text: "last RBF centre (reading 7)"}
  nn.width: {type: float, default: 2.0, bounds: "> 0", text: "b, RBF width (reading 7)"}
  nn.enabled: {type: bool, default: true, text: "false drops Ŵ^T S(Z) (an ablation)"}
  singularity_tolerance: {type: float, default: 0.0, bounds: ">= 0", live: true, text: "ε_Y of the switch Y(z̃_2), eq. (26); the paper's is an exact zero"}
  diagnostics_every: {type: int, default: 5, bounds: ">= 1 and <= 1000000", text: "/controller/diagnostics on every N-th sample"}
  law: {type: str, default: adaptive_nn, pattern: ["[A-Za-z_][A-Za-z0-9_]*([.][A-Za-z_][A-Za-z0-9_]*)*", "an entry point of delayed_arm_sim.laws or a module path"], text: "the control law: adaptive_nn, pd_gravity, computed_torque or a plug-in (docs/LAWS.md)"}
  # the baselines, pd_gravity u = -K_p z_1 - K_d ż_1 + Ĝ(q) and computed_torque
  # u = M̂(q)(ÿ_r - K_d ż_1 - K_p z_1) + Ĉ q̇ + Ĝ(q), with the poles of the
  # paper's law linearised at q = 0 without the NN: K_i (s + k1),
  # K_i = k3 + 1/(2 η_i) + 1/(4 ϱ)
  pd_gravity.kp: {type: pair, default: [1890.5, 1415.5], bounds: "> 0", unit: N m/rad, live: true, text: "K_p of pd_gravity, K_i k1"}
  pd_gravity.kd: {type: pair, default: [99.5, 74.5], bounds: "> 0", unit: N m s/rad, live: true, text: "K_d of pd_gravity, K_i"}
  computed_torque.kp: {type: pair, default: [6353.0, 37546.0], bounds: "> 0", unit: 1/s^2, live: true, text: "K_p of computed_torque, K_i k1 / M_ii(0)"}
  computed_torque.kd: {type: pair, default: [334.4, 1976.1], bounds: "> 0", unit: 1/s, live: true, text: "K_d of computed_torque, K_i / M_ii(0)"}
  nominal.link_mass: {type: pair, default: [1.0, 0.7], bounds: "> 0", unit: kg, text: "m̂_a, m̂_b of the baselines' model (unset in a file: the plant's)"}
  nominal.link_length: {type: pair, default: [0.36, 0.32], bounds: "> 0", unit: m, text: "L̂_a, L̂_b"}
  nominal.link_com: {type: pair, default: [0.18, 0.16], bounds: "> 0", unit: m, text: "L̂_ca, L̂_cb"}
  nominal.link_inertia: {type: pair, default: [0.05612, 0.01978], bounds: "> 0", unit: kg m^2, text: "Î_a, Î_b"}
  nominal.gravity: {type: float, default: 9.81, unit: m/s^2, text: "ĝ"}

# a message stamped t_j reaches the receiver at t_j + d(t_j)
delay:
  model: {type: str, default: none, choices: [none, constant, sinusoid, jitter], text: "the delay model; none: no relay"}
  delay: {type: float, default: 0.0, bounds: ">= 0", unit: s, text: "constant: d"}
  amplitude: {type: float, default: 0.0, unit: s, text: "sinusoid: clamp(offset + amplitude sin(frequency t + phase), 0, max)"}
  frequency: {type: float, default: 0.0, unit: rad/s, text: "sinusoid frequency"}
  phase: {type: float, default: 0.0, unit: rad, text: "sinusoid phase"}
  offset: {type: float, default: 0.0, unit: s, text: "sinusoid offset"}
  max: {type: float, default: 0.1, bounds: ">= 0", unit: s, text: "sinusoid clamp"}
  jitter.min: {type: float, default: 0.0, bounds: ">= 0", unit: s, text: "jitter: uniform on [min, max), drawn from (seed, message index)"}
  jitter.max: {type: float, default: 0.0, bounds: ">= 0", unit: s, text: "jitter: upper end"}
  jitter.seed: {type: int, default: 0, bounds: ">= 0 and <= 9223372036854775807", text: "jitter seed"}
  loss.probability: {type: float, default: 0.0, bounds: ">= 0 and <= 1", text: "a lost message is never delivered; drawn from (seed, message index)"}
  loss.seed: {type: int, default: 0, bounds: ">= 0 and <= 9223372036854775807", text: "loss seed"}

recorder:
  output: {type: str, default: "", text: "bag directory to create (metadata.yaml + one .mcap); required"}
  topics: {type: strings, default: [], text: "what to record; empty: the five loop topics"}
  config_file: {type: str, default: "", text: "a parameter YAML stored in the bag (MCAP metadata delayed_arm_sim/config)"}
  config_text: {type: str, default: "", text: "the parameter YAML itself, instead of config_file"}
  stop_after_steps: {type: int, default: 0, bounds: ">= 0", text: "stop once /joint_states and /effort_command hold this many messages, and the rest of the run is in (0: at the run's end on /run_end)"}

player:
  bag: {type: str, default: "", text: "bag directory or .mcap file; required"}
  rate: {type: float, default: 1.0, bounds: "> 0", text: "playback speed factor"}
  topics: {type: strings, default: [], text: "what to republish; empty: every topic of the bag"}
  loop: {type: bool, default: false, text: "start over at the end"}
  wait_for_subscribers: {type: int, default: 0, bounds: ">= 0", text: "before the first message, wait until every topic has this many subscribers"}
