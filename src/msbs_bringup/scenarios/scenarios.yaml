# Named scenarios of the strategy comparison (`make demo`, `run_scenarios`).
#
# Each scenario is one lockstep run of the ROS graph (plant, sensor and controller in the composed
# `graph` executable, the recorder in its own process, all started from their installed
# executables) and writes one bag. `plant`,
# `sensor` and `controller` are ROS parameters given to the nodes at start-up; a segment runs one
# strategy for `duration` simulated seconds; `reset: true` puts plant and controller back to their
# initial conditions first (so strategies are compared from the same state within one bag);
# segment/event `plant:`/`controller:`/`sensor:` entries are set through the nodes'
# SetParameters services (what `ros2 param set` calls) at that exact step.
# The nodes' recording settings are their defaults (record taps, docs/recording.md).
defaults:
  seed: 1
  plant:
    mode: lockstep
    variant: nonlinear
  sensor: {}
  controller: {}

scenarios:
  s1_linear_pid_vs_feedback_decoupling:
    title: "Linear model: independent PID vs feedback decoupling"
    paper: "Section 4.1, Fig. 6-7, Tables 2-3"
    plant:
      variant: linear
      initial_z_cm: -0.002
    segments:
      - {strategy: pid, duration: 2.0}
      - {strategy: feedback_decoupling, duration: 2.0, reset: true}

  s2_nonlinear_pid_vs_geometric:
    title: "Nonlinear model from 0.57 deg pitch: independent PID vs geometric decoupling"
    paper: "Section 4.2, Fig. 9-10"
    plant:
      variant: nonlinear
      initial_pitch_deg: 0.57
    segments:
      - {strategy: pid, duration: 3.0}
      - {strategy: geometric, duration: 3.0, reset: true}

  s3_nonlinear_feedback_decoupling_mismatch:
    title: "Nonlinear model: feedback decoupling, exact vs mismatched controller model"
    paper: "Section 4.2, Fig. 8"
    # The paper's Kalman filter, without the load states: the comparison is the law's own
    # sensitivity to its model (the load states would estimate the mismatch's constant part,
    # docs/control.md "Load estimate").
    controller: {estimator.load_std: 0.0}
    plant:
      variant: nonlinear
      initial_pitch_deg: 0.57
    segments:
      - {strategy: feedback_decoupling, duration: 2.0, label: feedback_decoupling_exact}
      - strategy: feedback_decoupling
        duration: 2.0
        reset: true
        label: feedback_decoupling_mismatched
        controller:
          model_mismatch.mass: 1.15
          model_mismatch.inertia: 0.85
          model_mismatch.stiffness: 1.2

  s3b_feedback_decoupling_sustained_oscillation:
    title: "Nonlinear model: feedback decoupling, exact vs an over-estimated coil inductance (sustained oscillation)"
    paper: "Section 4.2, Fig. 8 (sustained low-amplitude, asymmetric oscillation)"
    # The mismatch that makes feedback decoupling oscillate without diverging (docs/control.md,
    # "Fig. 8"): the model's coil inductance 16 x the plant's; the decoupling law's coil
    # inversion is then 16 x too stiff, goes unstable near 155 Hz and the 20 V amplifier
    # bounds it. Mismatches of 10-20 % in every factor only slow the transient (s3).
    plant:
      variant: nonlinear
      initial_pitch_deg: 0.57
    segments:
      - {strategy: feedback_decoupling, duration: 2.0, label: feedback_decoupling_exact}
      - strategy: feedback_decoupling
        duration: 3.0
        reset: true
        label: feedback_decoupling_inductance_x16
        controller:
          model_mismatch.inductance: 16.0

  s4_live_switch_pid_to_geometric:
    title: "Live switch pid -> geometric through the parameter service"
    paper: "Section 4.2 (switching is this project's addition)"
    plant:
      variant: nonlinear
      initial_pitch_deg: 0.57
    segments:
      - {strategy: pid, duration: 2.0}
      - {strategy: geometric, duration: 3.0}

  s6_live_switch_pid_to_feedback_decoupling:
    title: "Live switch pid -> feedback_decoupling (geometric captures first) through the parameter service"
    paper: "Section 4.2 (switching is this project's addition)"
    plant:
      variant: nonlinear
      initial_pitch_deg: 0.57
    segments:
      - {strategy: pid, duration: 2.0}
      - {strategy: feedback_decoupling, duration: 2.0}

  s7_live_switch_geometric_pid_geometric:
    title: "Live switches geometric -> pid -> geometric"
    paper: "Section 4.2 (switching is this project's addition)"
    plant:
      variant: nonlinear
      initial_pitch_deg: 0.57
    segments:
      - {strategy: geometric, duration: 1.0}
      - {strategy: pid, duration: 1.0}
      - {strategy: geometric, duration: 2.0}

  s8_live_switch_under_wind_on:
    title: "Wind on under pid, then live switches pid -> geometric -> feedback_decoupling"
    paper: "Eq. 3 (F_L); switching is this project's addition"
    plant:
      variant: nonlinear
    segments:
      - strategy: pid
        duration: 1.2
        events: [{at: 0.5, plant: {dynamic_pressure: 2000.0}}]
      - {strategy: geometric, duration: 1.0}
      - {strategy: feedback_decoupling, duration: 1.5}

  s5_wind_on_step:
    title: "Wind on: step in aerodynamic lift and pitching moment, each strategy"
    paper: "Eq. 3 (F_L), Section 1 (balance function)"
    plant:
      variant: nonlinear
    segments:
      - strategy: pid
        duration: 2.0
        events: [{at: 0.5, plant: {dynamic_pressure: 2000.0}}]
      - strategy: feedback_decoupling
        duration: 2.0
        reset: true
        plant: {dynamic_pressure: 0.0}
        events: [{at: 0.5, plant: {dynamic_pressure: 2000.0}}]
      - strategy: geometric
        duration: 2.0
        reset: true
        plant: {dynamic_pressure: 0.0}
        events: [{at: 0.5, plant: {dynamic_pressure: 2000.0}}]

  s9_paper_linear_200hz:
    title: "Paper's linear simulation: voltage-output per-end PID, 200 Hz anti-phase oscillation"
    paper: "Section 4.1, Fig. 6, Table 2 (vibration frequency 200 Hz)"
    # Variant: fast coil (L = 40 uH, L/R = 0.17 ms), no amplifier limits, 0.1 ms period
    # (docs/parameters.md, "Variants"). Gains: the paper's ratios (kd/kp = 0.95/17 s,
    # ki/kp = 53/17 1/s, N = 373 rad/s) at 1.02 x the kp where the sampled pitch loop becomes
    # unstable (docs/control.md, "Voltage-output pid"): the pitch mode grows at about 3 1/s.
    params_file: msbs_params_paper_200hz.yaml
    plant:
      variant: linear
      initial_pitch_deg: 0.57
      command_reject_voltage: 1.0e+5
    sensor:
      sample_period: 1.0e-4
      latency_samples: 0
      current_range: 4000.0
    controller:
      estimator.latency_steps: 0
      pid.output: voltage
      pid.kp: 3850.0
      pid.ki: 12003.0
      pid.kd: 215.1
      pid.n: 373.0
    segments:
      - {strategy: pid, duration: 1.1}

  s10_experiment_60v_pid:
    title: "Experiment's amplifier headroom: 60 V, independent PID limit cycle near 72 Hz"
    paper: "Section 4.3, Fig. 12 (66.7 Hz anti-phase oscillation)"
    params_file: msbs_params_60v.yaml
    plant:
      variant: nonlinear
      initial_pitch_deg: 0.57
    segments:
      - {strategy: pid, duration: 2.0}
