# Parameter variant: the experiment's amplifier headroom (Section 4.3, Fig. 12: a 66.7 Hz anti-phase
# oscillation under per-end PID). The default set (msbs_params.yaml) with a 60 V amplifier; the
# default pid then limit-cycles near 72 Hz (scenario s10_experiment_60v_pid).
# Loaded by msbs_core.params.load_params(path); reasoning: docs/parameters.md, "Variants".
model:
  mass: 1.2                 # m [kg]
  pitch_inertia: 0.02025    # J_y [kg m^2] = m * body_length^2 / 12 (slender rod)
  magnet_length: 0.40       # L_per [m]; magnet poles = model ends = sensed points z_e1, z_e5
  body_length: 0.45         # [m]
coils:
  k_m: 1.04e-4              # [N m^3/A] (Eq. 6); gives a bias current of ~5.0 A per pair
  gap_upper: 0.06           # upper core face to model axis at nominal height [m]
  gap_lower: 0.10           # lower core face to model axis [m]; > gap_upper -> open-loop unstable
  x_front: 0.20             # front pair (1+3) x position relative to the CoM [m] (= +L_per/2)
  x_rear: -0.20             # rear pair (5+7) x position [m] (= -L_per/2)
  resistance_front: 0.23    # R_vf [ohm] (Eq. 15; Eq. 40's 0.23)
  resistance_rear: 0.23     # R_vb [ohm] (Eq. 16)
  inductance_front: 0.0115  # L_vf [H] (L/R = 50 ms)
  inductance_rear: 0.0115   # L_vb [H]
  v_max: 60.0               # amplifier voltage limit [V] (default set: 20 V)
  i_max: 15.0               # amplifier current limit [A]
  stiffness_scale: 1.0      # factor on k_z in the analytic linear model only (robustness studies)
stops:
  z_min: -0.015             # lowest end height (resting on the lower support) [m]
  z_max: 0.015              # highest end height (touching the upper support) [m]
  stiffness: 1.0e+5         # penalty contact stiffness per end [N/m]
  damping: 200.0            # contact damping per end [N s/m]
  damping_depth: 1.0e-4     # penetration over which the damping ramps in [m]
aero:
  dynamic_pressure: 0.0     # q at t = 0 [Pa]; 0 = wind off
  reference_area: 1.9635e-3 # S [m^2], body cross-section of a 50 mm diameter body
  reference_length: 0.45    # c [m], body length
  cl0: 0.1                  # [-] small built-in asymmetry: a wind-on step lifts at zero pitch
  cl_alpha: 2.0             # [1/rad] slender-body lift slope
  cm0: 0.02                 # [-]
  cm_alpha: -0.5            # [1/rad] statically stable (finned) missile, about the CoM
  step_time: null           # simulated time of a step in q [s]; null = no step
  dynamic_pressure_after: 0.0  # q after the step [Pa]
timing:
  control_period: 0.0005    # dt [s] (0.5 ms, Section 4.3)
  substeps: 4               # RK4 steps per control period (docs/plant.md)
gravity: 9.80665            # g [m/s^2]
