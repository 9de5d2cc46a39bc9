# run 17 of sweep keeps-going (/work/wt-fe8/drake_vic/experiment/sweeps/keeps-going.yaml), sample 4, seed 621946132
name: people-figure8
description: a 6 x 3 cm figure-eight at ~2 s on the table, human-like timing (3 %
  jitter std, +10 % drift)
standstill: 2.0
demonstrations:
- name: circle
  shape: circle
  surface: board
  center: [0.0, -0.08]
  size: [0.04166327468737925]
  direction_deg: 0.0
  yaw_deg: 0.0
  period: 3.4999496993553816
  cycles: 8.0
  press_depth: 0.01721842748684665
  tilt_deg: 0.0
  autonomous_duration: 14.996901412280417
  recording: ''
  quaternion: wxyz
  frame: surface
  human:
    period_jitter: 0.02341110284510488
    amplitude_jitter: 0.018372493907395933
    period_drift: -0.06322699385403976
    dwell: 0.07906122309043538
    hesitation_cycle: -1
    hesitation_duration: 0.0
    seed: 4307
    release_when_autonomous: false
    release_delay: 1.0
board_moves: []
pushes: []
sensor_faults: []
profile: default
controller:
  dmp:
    alpha: 48.0
    beta: 12.0
    alpha_z: 48.0
    beta_z: 12.0
    num_kernels: 25
    kernel_width_factor: 2.5
    forgetting_factor: 0.999
    initial_covariance: 1.0
    filter_cutoff_hz: 10.0
    min_period: 0.5
    max_period: 60.0
    integration_substeps: 1
    phase_coupling: 5.0
    phase_coupling_limit: 0.5
    catch_up_periods: 2.0
    catch_up_window: 30.0
    catch_up_sample_time: 0.04
  afo:
    a: 50.0
    eta: 1.0
    omega_min: 0.5235987755982988
    omega_max: 4.1887902047863905
    amplitude_bound: 0.3
    initial_omega: 1.4829412859290334
    sigmoid_steepness: 1000000.0
    sigmoid_threshold: 5.0e-06
    variance_window: 10.0
    variance_sample_rate: 25.0
    normalize_coupling: true
    normalize_reference_amplitude: 0.05
    normalize_min_amplitude: 0.005
    selector_guard: true
    guard_max_residual_ratio: 0.25
    guard_time_constant: 2.0
    coupling_limit: 0.3
    alpha0_period_mean: true
    selector: !FundamentalSelector
      readout:
        threshold: 0.2
        min_overlap: 1.0
        tolerance: 0.25
        time_constant: 0.3
      aperiodicity_limit: 0.3
      orientation_length: 0.1
      channel_match_tolerance: 0.1
      channel_switch_margin: 0.1
      candidate_motion_share: 0.1
      analysis_periods: 3.0
      detection_periods: 2.0
      span_growth: 0.5
      period_window: 36.0
  autonomy:
    gamma_r_min: 0.2
    k_r: 0.25
    nu1: 4500.0
    nu2: 15.0
    xi_min: 0.2
    tau_xi: 0.5
    L: [1.0, 1.0, 0.2, 0.1, 0.1, 0.1]
    G: [1.0, 1.0, 1.0, 0.1, 0.1, 0.1]
    motion_sigmoid_steepness: 20000.0
    motion_sigmoid_threshold: 0.000625
    motion_gate_rise_only: true
    timing_tolerance_speed: 0.01
    takeover_gamma: 0.95
    initial_gamma: 0.0
    initial_xi: 0.0
  tank:
    h_des: [0.0, 0.0, 5.0, 0.0, 0.0, 0.0]
    K_min: [1.0, 1.0, 1.0, 0.001, 0.001, 0.001]
    K_am: [1400.0, 1400.0, 600.0, 60.0, 60.0, 70.0]
    K_max: [1400.0, 1400.0, 1000.0, 100.0, 100.0, 100.0]
    Q: [3200.0, 3200.0, 3200.0, 32.0, 32.0, 32.0]
    R_min: [0.1, 0.1, 0.1, 0.01, 0.01, 0.01]
    R_am: [10.0, 10.0, 0.1, 10.0, 10.0, 10.0]
    h_max: [40.0, 40.0, 40.0, 10.0, 10.0, 10.0]
    T_min: 0.1
    T_max: 2.0
    rho_p: -1.1
    rho_q: -1.4
    initial_energy: 1.0
    damping_ratio: 0.707
    Lambda: [1.0, 1.0, 1.0, 0.1, 0.1, 0.1]
    osqp_eps_abs: 1.0e-07
    osqp_eps_rel: 1.0e-07
    osqp_max_iter: 1000
  fdcc:
    link_mass: 0.1
    link_rotational_inertia: 1.0e-06
    end_mass: 1.0
    end_rotational_inertia: 0.05
    error_scale: 1.0
    velocity_damping: 0.997
    compliant_damping: [27.5, 27.5, 27.5, 0.3, 0.3, 0.3]
    joint_position_lower: [-6.283185307179586, -6.283185307179586, -3.141592653589793,
      -6.283185307179586, -6.283185307179586, -6.283185307179586]
    joint_position_upper: [6.283185307179586, 6.283185307179586, 3.141592653589793,
      6.283185307179586, 6.283185307179586, 6.283185307179586]
    joint_velocity_limit: [3.141592653589793, 3.141592653589793, 3.141592653589793,
      3.141592653589793, 3.141592653589793, 3.141592653589793]
    max_command_step: 0.01
    max_tracking_error: 0.1
    tcp_speed_limit: 0.0
    tcp_angular_speed_limit: 0.0
    tcp_offset_xyz: [0.0, 0.0, 0.16]
    tcp_offset_rpy: [0.0, 0.0, 0.0]
    tare_duration: 0.2
    wrench_lowpass_cutoff: 60.0
    deadband_force: 0.5
    deadband_torque: 0.05
    ft_range: [500.0, 500.0, 1000.0, 20.0, 20.0, 20.0]
    stuck_samples: 0
    max_force_step: 30.0
    max_torque_step: 3.0
    jump_hold_time: 0.05
    wrench_max: [40.0, 40.0, 40.0, 10.0, 10.0, 10.0]
  press_offset: 0.01
  press_force_gain: 0.006
  press_depth_max: 0.05
  friction_lead:
    enabled: true
    time_constant: 1.0
    min_speed: 0.01
    min_autonomy: 0.95
    max_force: 5.0
  timing_follower:
    enabled: true
    proportional_gain: 10.0
    integral_gain: 6.0
    deadband: 0.005
    lead_time_constant: 0.25
    max_rate_change: 0.25
    min_speed: 0.01
    min_autonomy: 0.95
    settle_periods: 0.5
operator:
  stiffness: 400.0
  damping: 40.0
  rotational_stiffness: 6.0
  rotational_damping: 0.3
  force_limit: 40.0
  torque_limit: 3.0
  ramp_time: 0.5
  approach_time: 3.0
station:
  time_step: 0.002
  discrete_contact_approximation: lagged
  base_position: [0.0, 0.0, 1.7]
  base_rpy: [3.141592653589793, 0.0, 0.0]
  initial_joint_positions: [-0.11979, -2.93874, 1.67141, 2.83813, -1.5708, -1.45101]
  servo_kp: [20000.0, 20000.0, 10000.0, 2000.0, 2000.0, 1000.0]
  servo_kd: [400.0, 400.0, 200.0, 20.0, 20.0, 10.0]
  servo_velocity_from_command: true
  sponge_hydroelastic_modulus: 3000.0
  sponge_hunt_crossley_dissipation: 10.0
  sponge_relaxation_time: 0.01
  friction: 0.33502999486932705
  table_top_position: [0.15, 0.0, 0.75]
  table_rpy: [0.0, 0.0, 0.0]
  board_top_position: [0.38, 0.18, 0.768]
  board_rpy: [0.0, 0.0, 0.0]
  tslot_top_position: [0.38, -0.2, 0.84]
  tslot_rpy: [0.0, 0.0, 0.0]
  board_kp: 200000.0
  board_kd: 1000.0
  ft_force_noise_std: 0.0
  ft_torque_noise_std: 0.0
  ft_bias: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
  seed: 621946132
