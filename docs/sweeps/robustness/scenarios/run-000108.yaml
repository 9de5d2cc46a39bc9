# run 108 of sweep robustness (/work/wt/sweep200/drake_vic/experiment/sweeps/robustness.yaml), sample 108, seed 1875861188
name: edge
description: teach a line along the table edge, then run it alone
standstill: 2.0
demonstrations:
- name: demo
  shape: circle
  surface: board
  center: [0.0, -0.08]
  size: [0.07262610034557668]
  direction_deg: 0.0
  yaw_deg: 0.0
  period: 3.5420353025644484
  cycles: 5.0
  press_depth: 0.022329872600212082
  tilt_deg: 0.0
  autonomous_duration: 20.0
  recording: ''
  human:
    period_jitter: 0.025683555557603207
    amplitude_jitter: 0.010371016296802111
    period_drift: -0.05355589999599775
    dwell: 0.0712656099603286
    hesitation_cycle: -1
    hesitation_duration: 0.0
    seed: 658224
board_moves:
- after_demonstration: 0
  start: 7.906733493824532
  duration: 3.0
  displacement: [-0.027668368390321357, 0.016969758703184, 0.00854529352489699]
  return_after: 4.0
pushes:
- after_demonstration: 0
  start: 10.150299487515973
  duration: 0.5
  wrench: [-10.759275059995925, -6.046921350703498, 0.0, 0.0, 0.0, 0.0]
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
    phase_coupling: 0.0
    phase_coupling_limit: 0.5
  afo:
    a: 50.0
    eta: 1.0
    omega_min: 0.7
    omega_max: 3.141592653589793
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
    period_readout: window
    window_period_threshold: 0.2
    window_min_overlap: 1.0
    window_period_tolerance: 0.25
    window_period_time_constant: 0.3
    selector: paper
    aperiodicity_limit: 0.3
    orientation_length: 0.1
    channel_match_tolerance: 0.1
    channel_switch_margin: 0.1
    analysis_periods: 3.0
    detection_periods: 0.0
    fundamental_hysteresis: false
    period_window: 0.0
  autonomy:
    gamma_r_min: 0.1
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
    initial_gamma: 0.0
    initial_xi: 0.0
  tank:
    h_des: [0.0, 0.0, 5.0, 0.0, 0.0, 0.0]
    K_min: [1.0, 1.0, 1.0, 0.001, 0.001, 0.001]
    K_am: [1200.0, 1200.0, 600.0, 60.0, 60.0, 70.0]
    K_max: [1200.0, 1200.0, 1000.0, 100.0, 100.0, 100.0]
    Q: [3200.0, 3200.0, 3200.0, 32.0, 32.0, 32.0]
    R_min: [0.1, 0.1, 0.1, 0.01, 0.01, 0.01]
    R_am: [10.0, 10.0, 1.0, 10.0, 10.0, 10.0]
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
    joint_position_lower: [-6.283185307179586, -6.283185307179586, -3.141592653589793,
      -6.283185307179586, -6.283185307179586, -6.283185307179586]
    joint_position_upper: [6.283185307179586, 6.283185307179586, 3.141592653589793,
      6.283185307179586, 6.283185307179586, 6.283185307179586]
    joint_velocity_limit: [3.141592653589793, 3.141592653589793, 3.141592653589793,
      3.141592653589793, 3.141592653589793, 3.141592653589793]
    max_command_step: 0.01
    max_tracking_error: 0.1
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
  sponge_hydroelastic_modulus: 5124.829136197091
  sponge_hunt_crossley_dissipation: 10.0
  sponge_relaxation_time: 0.01
  friction: 0.45737810002902546
  table_top_position: [0.15, 0.0, 0.75]
  table_rpy: [0.0, 0.0, 0.0]
  board_top_position: [0.38, 0.18, 0.768]
  board_rpy: [0.0, 0.0, 0.0]
  tslot_top_position: [0.38, -0.2, 0.84]
  tslot_rpy: [0.0, 0.0, 0.0]
  board_kp: 200000.0
  board_kd: 1000.0
  ft_force_noise_std: 0.1979037874854852
  ft_torque_noise_std: 0.019895961044872634
  ft_bias: [0.7902804468398608, -1.4852929073804664, 0.3224081707109028, -0.01856819942247787,
    0.009622864628601532, -0.008739647129252608]
  seed: 1875861188
