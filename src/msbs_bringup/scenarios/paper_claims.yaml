# The paper's claims, as data, beside which `make demo` puts the values measured from the bags.
# `paper` is the value as printed; `min`/`max` are this project's acceptance bounds (what the
# scenarios must show, tests/test_scenarios_must_show.py), not the paper's numbers; `note` says why the project differs where it does.
# Metric keys and units: docs/analysis.md. Segments are counted from 0 within a scenario.
claims:
  # --- Section 4.1, linear model (scenario s1), Tables 2 and 3, Fig. 6-7 ---------------------
  - id: t2_x1_sse_pid
    source: Table 2
    claim: steady-state error of x1 (front end), without decoupling
    paper: 0.001033
    unit: m
    scenario: s1_linear_pid_vs_feedback_decoupling
    strategy: pid
    metric: steady_state_error_front
    note: >-
      The paper's 1 mm is the mean offset of a 200 Hz, 2 mm limit cycle; here the pitch mode of
      the per-end PID saturates into a 35 Hz limit cycle (docs/control.md), whose mean offset
      this is.
  - id: t2_x1_sse_fd
    source: Table 2
    claim: steady-state error of x1 with feedback decoupling (zero)
    paper: 0
    unit: m
    scenario: s1_linear_pid_vs_feedback_decoupling
    strategy: feedback_decoupling
    metric: steady_state_error_front
    min: -1.4e-5
    max: 1.4e-5
    note: bound = one effective CCD pixel (14 um), the sensor resolution
  - id: t3_x4_sse_fd
    source: Table 3
    claim: steady-state error of x4 (rear end) with feedback decoupling (zero)
    paper: 0
    unit: m
    scenario: s1_linear_pid_vs_feedback_decoupling
    strategy: feedback_decoupling
    metric: steady_state_error_rear
    min: -1.4e-5
    max: 1.4e-5
    note: bound = one effective CCD pixel (14 um)
  - id: t2_x1_peak_pid
    source: Table 2
    claim: peak value of x1 without decoupling
    paper: 0.0943
    unit: m
    scenario: s1_linear_pid_vs_feedback_decoupling
    strategy: pid
    metric: peak_front
    note: >-
      The paper's peak values (9 cm) exceed any physical gap of an MSBS; its units or set-point are
      not stated. Here the step is a 2 mm heave offset from rest, the peak the largest excursion.
  - id: t2_x1_peak_fd
    source: Table 2
    claim: peak value of x1 with feedback decoupling
    paper: 0.0824
    unit: m
    scenario: s1_linear_pid_vs_feedback_decoupling
    strategy: feedback_decoupling
    metric: peak_front
  - id: t2_x1_freq_pid
    source: Table 2, Fig. 6
    claim: vibration frequency of x1 without decoupling
    paper: 200
    unit: Hz
    scenario: s1_linear_pid_vs_feedback_decoupling
    strategy: pid
    metric: vibration_frequency_front
    note: >-
      The frequency of the pitch limit cycle depends on the unstated coil, amplifier and gain
      values; on this parameter set the pitch loop of the per-end PID goes unstable near 74 Hz and
      saturates into a lower-frequency limit cycle (docs/control.md). The 200 Hz variant of
      scenario s9 (voltage-output PID, fast coil, no limits) reproduces it (f6_freq_pid_variant).
  - id: t2_x1_freq_fd
    source: Table 2
    claim: vibration frequency of x1 with feedback decoupling (none)
    paper: 0
    unit: Hz
    scenario: s1_linear_pid_vs_feedback_decoupling
    strategy: feedback_decoupling
    metric: vibration_frequency_front
    max: 0
    note: 0 Hz = spectral peak below the 10 um vibration threshold (docs/analysis.md)
  - id: t3_x4_freq_pid
    source: Table 3
    claim: vibration frequency of x4 without decoupling
    paper: 200
    unit: Hz
    scenario: s1_linear_pid_vs_feedback_decoupling
    strategy: pid
    metric: vibration_frequency_rear
  - id: s41_amplitude_pid
    source: Section 4.1, Fig. 6
    claim: amplitude of the anti-phase oscillation without decoupling
    paper: 0.002
    unit: m
    scenario: s1_linear_pid_vs_feedback_decoupling
    strategy: pid
    metric: vibration_amplitude_front
  - id: s41_phase_pid
    source: Section 4.1, Fig. 6
    claim: front/rear phase difference without decoupling (anti-phase)
    paper: 180
    unit: deg
    scenario: s1_linear_pid_vs_feedback_decoupling
    strategy: pid
    metric: phase_difference
    min: 160
    max: 180
  # --- Section 4.2, nonlinear model from 0.57 deg (scenario s2), Fig. 9-10 ---------------------
  - id: s42_pid_phase
    source: Section 4.2, Fig. 9
    claim: independent PID on the nonlinear model, anti-phase oscillation (phase difference)
    paper: 180
    unit: deg
    scenario: s2_nonlinear_pid_vs_geometric
    strategy: pid
    metric: phase_difference
    min: 160
    max: 180
  - id: s42_pid_sustained
    source: Section 4.2, Fig. 9
    claim: the oscillation under independent PID is sustained (last-second RMS / second before)
    paper: sustained
    unit: '-'
    scenario: s2_nonlinear_pid_vs_geometric
    strategy: pid
    metric: sustain_ratio_front
    min: 0.5
  - id: s42_pid_pitch_amplitude
    source: Section 4.2, Fig. 9
    claim: steady-state pitch oscillation amplitude under independent PID
    paper: 1.8
    unit: deg
    scenario: s2_nonlinear_pid_vs_geometric
    strategy: pid
    metric: pitch_amplitude_deg
    note: >-
      The limit-cycle amplitude is set by the actuator limits (V_max, i_max) and the coil time
      constant, which the paper does not give; here it is smaller (docs/control.md).
  - id: s42_geometric_final_pitch
    source: Section 4.2, Fig. 9
    claim: geometric decoupling brings the pitch from 0.57 deg to 0 deg (largest |pitch| in the tail)
    paper: 0
    unit: deg
    scenario: s2_nonlinear_pid_vs_geometric
    strategy: geometric
    metric: pitch_tail_max_abs_deg
    max: 0.01
  - id: s42_geometric_overshoot
    source: Section 4.2, Fig. 9
    claim: geometric decoupling converges without overshoot (pitch overshoot, % of the initial offset)
    paper: 0
    unit: '%'
    scenario: s2_nonlinear_pid_vs_geometric
    strategy: geometric
    metric: pitch_overshoot
    max: 2
  - id: s42_geometric_no_vibration
    source: Section 4.2, Fig. 10
    claim: no oscillation under geometric decoupling (pitch spectral peak, last second)
    paper: 0
    unit: rad
    scenario: s2_nonlinear_pid_vs_geometric
    strategy: geometric
    metric: pitch_vibration_amplitude
    max: 1.0e-4
  # --- Section 4.2, Fig. 8: feedback decoupling degrades with model mismatch (scenario s3) -----
  - id: s42_fd_exact_rms
    source: Section 4.2, Fig. 8
    claim: feedback decoupling, exact model, nonlinear plant (RMS front error)
    paper: stable tracking
    unit: m
    scenario: s3_nonlinear_feedback_decoupling_mismatch
    segment: 0
    metric: rms_error_front
  - id: s42_fd_mismatch_rms
    source: Section 4.2, Fig. 8
    claim: feedback decoupling, mismatched model (RMS front error; the paper reports sustained
      low-amplitude, asymmetric oscillations)
    paper: degraded
    unit: m
    scenario: s3_nonlinear_feedback_decoupling_mismatch
    segment: 1
    metric: rms_error_front
  - id: s42_fd_inductance_oscillation
    source: Section 4.2, Fig. 8
    claim: feedback decoupling, model inductance 16x the plant's - sustained low-amplitude
      oscillation (spectral amplitude of the front end, last second)
    paper: sustained low-amplitude oscillation
    unit: m
    scenario: s3b_feedback_decoupling_sustained_oscillation
    segment: 1
    metric: vibration_amplitude_front
    min: 5.0e-6
    max: 1.0e-4
    note: >-
      Moderate mismatches (10-20 % in every factor) only slow the transient (s3); the
      oscillation needs the decoupling law's coil inversion to be far too stiff, bounded by the
      20 V amplifier (docs/control.md, "Fig. 8").
  # --- Section 4.1, Fig. 6 on the 200 Hz variant (scenario s9) ---------------------------------
  - id: f6_freq_pid_variant
    source: Table 2, Fig. 6
    claim: vibration frequency of x1 without decoupling, voltage-output PID, fast coil, no limits
    paper: 200
    unit: Hz
    scenario: s9_paper_linear_200hz
    strategy: pid
    metric: vibration_frequency_front
    min: 180
    max: 220
    note: variant msbs_params_paper_200hz.yaml (docs/parameters.md, "Variants")
  - id: f6_phase_pid_variant
    source: Fig. 6
    claim: phase between the front and rear ends (anti-phase)
    paper: 180
    unit: deg
    scenario: s9_paper_linear_200hz
    strategy: pid
    metric: phase_difference
    min: 165
    max: 180
  # --- Section 4.3, Fig. 12 with a 60 V amplifier (scenario s10) ----------------------------------
  - id: f12_freq_pid_60v
    source: Section 4.3, Fig. 12
    claim: vibration frequency of the independent-PID oscillation in the experiment
    paper: 66.7
    unit: Hz
    scenario: s10_experiment_60v_pid
    strategy: pid
    metric: phase_frequency
    min: 56.7
    max: 76.7
    note: >-
      variant msbs_params_60v.yaml; the limit cycle of a saturating amplifier, 72 Hz here (the
      amplitude, 0.5 mm peak-to-peak, is set by this model's coil and current limit)
  # --- live switches (this project's addition; docs/control.md "Switching") -------------------
  - id: s4_switch_no_contact
    source: Section 4.2 (switching)
    claim: after the live switch no end touches a stop (steps on a stop)
    paper: none
    unit: '-'
    scenario: s4_live_switch_pid_to_geometric
    segment: 1
    metric: stop_contact_steps
    max: 0
  - id: s4_switch_peak_pitch
    source: Section 4.2 (switching)
    claim: peak |pitch| after the live switch below the paper's initial offset 0.57 deg
    paper: 0.57
    unit: deg
    scenario: s4_live_switch_pid_to_geometric
    segment: 1
    metric: pitch_max_abs_deg
    max: 0.57
  - id: s4_switch_settled
    source: Section 4.2 (switching)
    claim: both ends within 50 um of their setpoints from 0.3 s after the live switch
    paper: none
    unit: m
    scenario: s4_live_switch_pid_to_geometric
    segment: 1
    metric: end_error_max_after_settle
    max: 5.0e-5
  - id: s6_switch_no_contact
    source: Section 4.2 (switching)
    claim: after the live switch no end touches a stop (steps on a stop)
    paper: none
    unit: '-'
    scenario: s6_live_switch_pid_to_feedback_decoupling
    segment: 1
    metric: stop_contact_steps
    max: 0
  - id: s6_switch_peak_pitch
    source: Section 4.2 (switching)
    claim: peak |pitch| after the live switch below the paper's initial offset 0.57 deg
    paper: 0.57
    unit: deg
    scenario: s6_live_switch_pid_to_feedback_decoupling
    segment: 1
    metric: pitch_max_abs_deg
    max: 0.57
  - id: s6_switch_settled
    source: Section 4.2 (switching)
    claim: both ends within 50 um of their setpoints from 0.3 s after the live switch
    paper: none
    unit: m
    scenario: s6_live_switch_pid_to_feedback_decoupling
    segment: 1
    metric: end_error_max_after_settle
    max: 5.0e-5
  - id: s7_switch_no_contact
    source: Section 4.2 (switching)
    claim: after the live switch no end touches a stop (steps on a stop)
    paper: none
    unit: '-'
    scenario: s7_live_switch_geometric_pid_geometric
    segment: 2
    metric: stop_contact_steps
    max: 0
  - id: s7_switch_peak_pitch
    source: Section 4.2 (switching)
    claim: peak |pitch| after the live switch below the paper's initial offset 0.57 deg
    paper: 0.57
    unit: deg
    scenario: s7_live_switch_geometric_pid_geometric
    segment: 2
    metric: pitch_max_abs_deg
    max: 0.57
  - id: s7_switch_settled
    source: Section 4.2 (switching)
    claim: both ends within 50 um of their setpoints from 0.3 s after the live switch
    paper: none
    unit: m
    scenario: s7_live_switch_geometric_pid_geometric
    segment: 2
    metric: end_error_max_after_settle
    max: 5.0e-5
  - id: s8_switch_no_contact
    source: Section 4.2 (switching)
    claim: after the live switch no end touches a stop (steps on a stop)
    paper: none
    unit: '-'
    scenario: s8_live_switch_under_wind_on
    segment: 1
    metric: stop_contact_steps
    max: 0
  - id: s8_switch_peak_pitch
    source: Section 4.2 (switching)
    claim: peak |pitch| after the live switch below the paper's initial offset 0.57 deg
    paper: 0.57
    unit: deg
    scenario: s8_live_switch_under_wind_on
    segment: 1
    metric: pitch_max_abs_deg
    max: 0.57
  - id: s8_switch_settled
    source: Section 4.2 (switching)
    claim: both ends within 50 um of their setpoints from 0.3 s after the live switch
    paper: none
    unit: m
    scenario: s8_live_switch_under_wind_on
    segment: 1
    metric: end_error_max_after_settle
    max: 5.0e-5
