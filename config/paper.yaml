# The paper's simulation example (section 4), as a ROS 2 parameter file:
#
#   ros2 run delayed_arm_sim plant --ros-args --params-file config/paper.yaml
#   ros2 run delayed_arm_sim plant --ros-args --params-file config/paper.yaml -p duration:=2.0
#   delayed-arm run --config config/paper.yaml
#
# (a -p after the file wins over the file.)  Symbols and equation numbers are
# the paper's; docs/MODEL.md pins the reading where the paper is silent or
# misprints (its "Readings" table, cited here as "reading N");
# docs/INTERFACES.md lists every parameter with its unit, bounds and whether
# a running node takes a new value.  Keys marked "project" are this
# project's additions, not in the paper.  Lists are [joint 1, joint 2].
# Floats are written as floats: a ROS parameter's type comes from its default.

/**:
  ros__parameters:
    control_period: 0.0002          # T_s, s: controller sample period, zero-order hold (reading 9; docs/MODEL.md "Sampling")
    expected_recorders: 0           # project: recorders each publisher waits for before its first message
    run_id: ""                      # project: the run id in every loop message's header.frame_id; "": a node takes every message (delayed-arm run sets a fresh one)
    use_sim_time: false             # ROS: the nodes' ROS clock follows /clock (the plant publishes it)

plant:
  ros__parameters:
    # Arm, eq. (67)-(71), section 4
    link_mass: [1.0, 0.7]           # m_a, m_b, kg
    link_length: [0.36, 0.32]       # L_a, L_b, m
    link_com: [0.18, 0.16]          # L_ca, L_cb, m: link midpoints, L_a/2 and L_b/2
    link_inertia: [0.05612, 0.01978]  # I_a, I_b, kg m^2 (56.12e-3, 19.78e-3)
    gravity: 9.81                   # g, m/s^2, in G(q) of eq. (68)
    initial_position: [0.0, 0.0]    # q_1(0), q_2(0), rad
    initial_velocity: [0.0, 0.0]    # q̇_1(0), q̇_2(0), rad/s
    delay_term: paper               # T(q_d) of eq. (72) ("paper"), or T = 0 ("none")
    # ϑ_i(t) = clamp(offset + amplitude sin(frequency t + phase), 0, max), reading 1;
    # paper: ϑ_1 = 1.5 sin(0.8 t), ϑ_2 = 0.7 cos(1.2 t)
    delay:
      amplitude: [1.5, 0.7]
      frequency: [0.8, 1.2]         # rad/s
      phase: [0.0, 1.5707963267948966]  # rad; cos = sin(. + π/2)
      offset: [0.0, 0.0]            # s
      max: 1.5                      # ϑ_max, s
    # p(t) in eq. (67): p_i = offset + amplitude sin(frequency t + phase);
    # paper: p = [0.5 sin t + 1.5, 1.5 cos t + 0.5]
    disturbance:
      amplitude: [0.5, 1.5]
      frequency: [1.0, 1.0]         # rad/s
      phase: [0.0, 1.5707963267948966]  # rad
      offset: [1.5, 0.5]
    # project: how the plant node runs
    lockstep: true                  # project: step only on the command stamped t_k
    substeps: 1                     # project: RK4 steps per control period
    duration: 0.0                   # project: simulated s, then stop; 0: until stopped
    effort_limit: [0.0, 0.0]        # project: |u_i| clamp, N m; 0: no limit (the paper's)
    max_speed: 500.0                # project: divergence guard on |q̇_i|, rad/s
    clock_rate: 1000.0              # project: /clock messages per simulated second
    clock_readers: 1                # project: lockstep: /clock readers awaited before the first sample (the reference)
    command_timeout: 2.0            # project: wall s without the awaited command: warn
    command_timeout_limit: 30.0     # project: wall s without it: stop with an error

reference:
  ros__parameters:
    # y_r,i(t) = offset + amplitude sin(frequency t + phase), assumption 1;
    # paper: y_r = [1.5 sin t, 1.5 cos t]
    amplitude: [1.5, 1.5]           # rad
    frequency: [1.0, 1.0]           # rad/s
    phase: [0.0, 1.5707963267948966]  # rad
    offset: [0.0, 0.0]              # rad
    preview_points: 100             # project: points per /reference message, T_s apart
    lookahead: 0.05                 # project: simulated s published ahead of /clock

controller:
  ros__parameters:
    k1: [19.0, 19.0]                # k_1 = diag{19, 19}: virtual control s_2^0, eq. (73)/(10)
    k2: [37.0, 37.0]                # k_2: compensating signal r_2, eq. (15); not given, k_2 = k_3 (reading 6)
    k3: [37.0, 37.0]                # k_3 = diag{37, 37}: control u, eq. (74)
    eta: [0.01, 0.02]               # η = diag{0.01, 0.02}, eq. (74)
    rho: 0.02                       # ϱ, eq. (74)
    sigma: [0.005, 0.001]           # σ_1, σ_2: leakage of the adaptation, eq. (75)
    beta: 10.0                      # β, eq. (75)
    gamma: [0.5, 0.3]               # Γ_i = γ_i I_l: Γ_1 = 0.5 diag{ones(1, 20)}, Γ_2 = 0.3 ..., eq. (75)
    filter:                         # command filter F(t) ṡ_2 + s_2 = s_2^0, F(t) = a e^(-ω t) + c, eq. (76)
      a: 0.001                      # a
      omega: 0.001                  # ω, 1/s
      c: 0.001                      # c
    nn:                             # RBF networks Ŵ_i^T S(Z), one per joint (reading 7)
      nodes: 20                     # l_1 = l_2 = 20
      center_min: -2.0              # c_1 (centres c_j evenly from center_min to center_max)
      center_max: 2.0               # c_l
      width: 2.0                    # b in S_j(Z) = exp(-||Z - c_j 1||^2 / b^2)
      enabled: true                 # project: false drops the Ŵ^T S(Z) term (an ablation)
    singularity_tolerance: 0.0      # ε_Y of the switch Y(z̃_2), eq. (26); paper: exact zero
    diagnostics_every: 5            # project: /controller/diagnostics on every 5th sample (1 kHz)
    # project (issue 11): the law, and the baselines' gains and nominal model
    law: adaptive_nn                # adaptive_nn (the paper's) | pd_gravity | computed_torque
    pd_gravity:                     # u = -K_p z_1 - K_d ż_1 + Ĝ(q); the poles of the paper's law
      kp: [1890.5, 1415.5]          #   linearised at q = 0 without the NN: K_i k_1, N m/rad,
      kd: [99.5, 74.5]              #   K_i = k_3 + 1/(2 η_i) + 1/(4 ϱ), N m s/rad
    computed_torque:                # u = M̂(q)(ÿ_r - K_d ż_1 - K_p z_1) + Ĉ q̇ + Ĝ(q), same poles:
      kp: [6353.0, 37546.0]         #   K_i k_1 / M_ii(0), 1/s^2
      kd: [334.4, 1976.1]           #   K_i / M_ii(0), 1/s
    nominal:                        # M̂, Ĉ, Ĝ of the baselines; a key left out of a file takes plant's value
      link_mass: [1.0, 0.7]
      link_length: [0.36, 0.32]
      link_com: [0.18, 0.16]
      link_inertia: [0.05612, 0.01978]
      gravity: 9.81

# project (issue 11): transport delays on the loop's topics, relay node `delay`;
# model none: no relay.  A message stamped t_j reaches the receiver at t_j + d(t_j).
feedback_delay:                     # /joint_states -> /feedback_delay/joint_states -> controller
  ros__parameters:
    model: none                     # none | constant | sinusoid | jitter
    delay: 0.0                      # constant: d, s
    amplitude: 0.0                  # sinusoid: clamp(offset + amplitude sin(frequency t + phase), 0, max), s
    frequency: 0.0                  #   rad/s
    phase: 0.0                      #   rad
    offset: 0.0                     #   s
    max: 0.1                        #   s
    jitter:                         # jitter: uniform on [min, max), s, drawn from (seed, message index)
      min: 0.0
      max: 0.0
      seed: 0
    loss:                           # a lost message is never delivered; drawn from (seed, message index)
      probability: 0.0
      seed: 0
command_delay:                      # /effort_command -> /command_delay/effort_command -> plant
  ros__parameters:
    model: none
    delay: 0.0
    amplitude: 0.0
    frequency: 0.0
    phase: 0.0
    offset: 0.0
    max: 0.1
    jitter:
      min: 0.0
      max: 0.0
      seed: 0
    loss:
      probability: 0.0
      seed: 0
