# Default parameters of controller_node (values and reasoning: docs/control.md).
# The gain values equal msbs_core.control.gains.default_gains() (tested).
controller_node:
  ros__parameters:
    strategy: geometric            # pid | feedback_decoupling | geometric
    params_file: ''                # '' = msbs_core package default (read-only)
    setpoint.front: 0.0            # target height of the front end z_e1 [m]
    setpoint.rear: 0.0             # target height of the rear end z_e5 [m]
    max_measurement_age: 0.005     # fail-safe threshold on the age of valid positions [s]
    estimator.latency_steps: 1     # sensor latency assumed [control periods] (read-only)
    model_mismatch.mass: 1.0
    model_mismatch.inertia: 1.0
    model_mismatch.stiffness: 1.0
    model_mismatch.current_gain: 1.0
    model_mismatch.resistance: 1.0
    model_mismatch.inductance: 1.0
    pid.kp: 5598.0
    pid.ki: 35270.0
    pid.kd: 133.3
    pid.n: 800.0
    pid.anti_windup: back_calculation
    pid.tracking_time_constant: 0.0
    pid.output: current            # current (to the current loop) | voltage (Eq. 38/39's u)
    pid.setpoint_weight: 1.0
    geometric.kp_z: 3178.0
    geometric.ki_z: 15990.0
    geometric.kd_z: 57.89
    geometric.n_z: 800.0
    geometric.kp_theta: 287.6
    geometric.ki_theta: 1342.0
    geometric.kd_theta: 4.909
    geometric.n_theta: 800.0
    geometric.anti_windup: back_calculation
    geometric.b_z: 0.8961
    geometric.b_theta: 0.9034
    feedback_decoupling.ki: 432000.0
    feedback_decoupling.kp: 237600.0
    feedback_decoupling.kd: 11160.0
    feedback_decoupling.kdd: 182.0
    current_loop.bandwidth: 80.0
    current_loop.anti_windup: conditional_integration
