# The paper's simulation example (section 4), as a ROS 2 parameter file:
#
#   ros2 run delayed_arm_sim plant --ros-args --params-file config/paper.yaml
#   ros2 run delayed_arm_sim plant --ros-args --params-file config/paper.yaml -p duration:=2.0
#   delayed-arm run --config config/paper.yaml
#
# (a -p wins over the file.)  Everything below this header is generated from
# the parameter table, delayed_arm_sim/core/parameters.yaml
# (test/params_helpers.py defaults_file_text(); test/test_config_paper.py keeps
# them equal).
# Symbols and equation numbers are the paper's; docs/MODEL.md pins the
# reading where the paper is silent or misprints (its "Readings" table, cited
# as "reading N"); docs/INTERFACES.md lists every parameter with its bounds
# and whether a running node takes a new value.  "(project)" marks this
# project's additions, not in the paper.  Lists are [joint 1, joint 2].
# Floats are written as floats: a ROS parameter's type comes from its default.

/**:
  ros__parameters:
    control_period: 0.0002              # T_s, the control sample period (zero-order hold; reading 9) [s]
    expected_recorders: 0               # recorders each publisher waits for before its first message (project)
    run_id: ""                          # the run's id in every loop message's header.frame_id; a node takes only messages that carry it (empty: every message, a node started alone) (project)
    use_sim_time: false                 # rclpy's own: the node's ROS clock follows /clock

plant:
  ros__parameters:
    link_mass: [1.0, 0.7]               # m_a, m_b, eq. (67) [kg]
    link_length: [0.36, 0.32]           # L_a, L_b [m]
    link_com: [0.18, 0.16]              # L_ca, L_cb, joint to centre of mass (L_a/2, L_b/2) [m]
    link_inertia: [0.05612, 0.01978]    # I_a, I_b [kg m^2]
    gravity: 9.81                       # g in G(q), eq. (68) [m/s^2]
    initial_position: [0.0, 0.0]        # q(0) [rad]
    initial_velocity: [0.0, 0.0]        # q̇(0) [rad/s]
    delay_term: paper                   # paper: T(q_d) of eq. (72); none: T = 0 (project)
    delay:
      amplitude: [1.5, 0.7]             # ϑ_i = clamp(offset + amplitude sin(frequency t + phase), 0, max), reading 1; paper: 1.5 sin(0.8 t), 0.7 cos(1.2 t) [s]
      frequency: [0.8, 1.2]             # ϑ_i frequency [rad/s]
      phase: [0.0, 1.5707963267948966]  # ϑ_i phase (cos = sin(. + π/2)) [rad]
      offset: [0.0, 0.0]                # ϑ_i offset [s]
      max: 1.5                          # ϑ_max, the clamp of reading 1 [s] (project)
    disturbance:
      amplitude: [0.5, 1.5]             # p_i = offset + amplitude sin(frequency t + phase) in eq. (67); paper: 0.5 sin t + 1.5, 1.5 cos t + 0.5 [N m]
      frequency: [1.0, 1.0]             # p_i frequency [rad/s]
      phase: [0.0, 1.5707963267948966]  # p_i phase [rad]
      offset: [1.5, 0.5]                # p_i offset [N m]
    lockstep: true                      # step only on the command stamped t_k (project)
    substeps: 1                         # RK4 steps per control period (project)
    duration: 0.0                       # simulated time, then stop; 0: until stopped [s] (project)
    effort_limit: [0.0, 0.0]            # |u_i| clamp; 0: none (the paper's) [N m] (project)
    max_speed: 500.0                    # divergence guard on |q̇_i| [rad/s] (project)
    clock_rate: 1000.0                  # /clock messages per simulated second [Hz] (project)
    clock_readers: 1                    # lockstep: /clock readers awaited before the first sample, besides expected_recorders (the reference; 0 for a loop without one) (project)
    command_timeout: 2.0                # wall time without the awaited command: warn [s] (project)
    command_timeout_limit: 30.0         # wall time without it: stop with an error [s] (project)

reference:
  ros__parameters:
    amplitude: [1.5, 1.5]               # y_r,i = offset + amplitude sin(frequency t + phase), assumption 1; paper: 1.5 sin t, 1.5 cos t [rad]
    frequency: [1.0, 1.0]               # y_r,i frequency [rad/s]
    phase: [0.0, 1.5707963267948966]    # y_r,i phase [rad]
    offset: [0.0, 0.0]                  # y_r,i offset [rad]
    preview_points: 100                 # points per /reference message, T_s apart (project)
    lookahead: 0.05                     # simulated time published ahead of /clock, at most 200,000 control periods [s] (project)

controller:
  ros__parameters:
    k1: [19.0, 19.0]                    # k_1, virtual control s_2^0, eq. (10)
    k2: [37.0, 37.0]                    # k_2, compensating signal r_2, eq. (15); not given, k_2 = k_3 (reading 6)
    k3: [37.0, 37.0]                    # k_3, control u, eq. (30)
    eta: [0.01, 0.02]                   # η, control u, eq. (30)
    rho: 0.02                           # ϱ, control u, eq. (30)
    sigma: [0.005, 0.001]               # σ_i, leakage of the adaptation, eq. (32)
    beta: 10.0                          # β, adaptation, eq. (32)
    gamma: [0.5, 0.3]                   # γ_i in Γ_i = γ_i I, adaptation, eq. (32)
    filter:
      a: 0.001                          # a in F(t) = a e^(-ω t) + c of the command filter F(t) ṡ_2 + s_2 = s_2^0, eq. (76)
      omega: 0.001                      # ω in F(t), eq. (76) [1/s]
      c: 0.001                          # c in F(t), eq. (76)
    nn:
      nodes: 20                         # l, RBF nodes per joint
      center_min: -2.0                  # first RBF centre (reading 7) (project)
      center_max: 2.0                   # last RBF centre (reading 7) (project)
      width: 2.0                        # b, RBF width (reading 7) (project)
      enabled: true                     # false drops Ŵ^T S(Z) (an ablation) (project)
    singularity_tolerance: 0.0          # ε_Y of the switch Y(z̃_2), eq. (26); the paper's is an exact zero (project)
    diagnostics_every: 5                # /controller/diagnostics on every N-th sample (project)
    law: adaptive_nn                    # the control law: adaptive_nn, pd_gravity, computed_torque or a plug-in (docs/LAWS.md) (project)
    pd_gravity:
      kp: [1890.5, 1415.5]              # K_p of pd_gravity, K_i k1 [N m/rad] (project)
      kd: [99.5, 74.5]                  # K_d of pd_gravity, K_i [N m s/rad] (project)
    computed_torque:
      kp: [6353.0, 37546.0]             # K_p of computed_torque, K_i k1 / M_ii(0) [1/s^2] (project)
      kd: [334.4, 1976.1]               # K_d of computed_torque, K_i / M_ii(0) [1/s] (project)
    nominal:
      link_mass: [1.0, 0.7]             # m̂_a, m̂_b of the baselines' model (unset in a file: the plant's) [kg] (project)
      link_length: [0.36, 0.32]         # L̂_a, L̂_b [m] (project)
      link_com: [0.18, 0.16]            # L̂_ca, L̂_cb [m] (project)
      link_inertia: [0.05612, 0.01978]  # Î_a, Î_b [kg m^2] (project)
      gravity: 9.81                     # ĝ [m/s^2] (project)

feedback_delay:
  ros__parameters:
    model: none                         # the delay model; none: no relay (project)
    delay: 0.0                          # constant: d [s] (project)
    amplitude: 0.0                      # sinusoid: clamp(offset + amplitude sin(frequency t + phase), 0, max) [s] (project)
    frequency: 0.0                      # sinusoid frequency [rad/s] (project)
    phase: 0.0                          # sinusoid phase [rad] (project)
    offset: 0.0                         # sinusoid offset [s] (project)
    max: 0.1                            # sinusoid clamp [s] (project)
    jitter:
      min: 0.0                          # jitter: uniform on [min, max), drawn from (seed, message index) [s] (project)
      max: 0.0                          # jitter: upper end [s] (project)
      seed: 0                           # jitter seed (project)
    loss:
      probability: 0.0                  # a lost message is never delivered; drawn from (seed, message index) (project)
      seed: 0                           # loss seed (project)

command_delay:
  ros__parameters:
    model: none                         # the delay model; none: no relay (project)
    delay: 0.0                          # constant: d [s] (project)
    amplitude: 0.0                      # sinusoid: clamp(offset + amplitude sin(frequency t + phase), 0, max) [s] (project)
    frequency: 0.0                      # sinusoid frequency [rad/s] (project)
    phase: 0.0                          # sinusoid phase [rad] (project)
    offset: 0.0                         # sinusoid offset [s] (project)
    max: 0.1                            # sinusoid clamp [s] (project)
    jitter:
      min: 0.0                          # jitter: uniform on [min, max), drawn from (seed, message index) [s] (project)
      max: 0.0                          # jitter: upper end [s] (project)
      seed: 0                           # jitter seed (project)
    loss:
      probability: 0.0                  # a lost message is never delivered; drawn from (seed, message index) (project)
      seed: 0                           # loss seed (project)
