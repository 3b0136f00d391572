# Status of the suspension controller (topic /msbs/controller/status), one per control step.

# stamp: stamp of the measurement this status belongs to (simulated time) [s]
std_msgs/Header header
# control step index k [-]
uint64 step
# active strategy: "pid", "feedback_decoupling" or "geometric"
string strategy
# strategy before the last switch ("" if there was none)
string previous_strategy
# simulated time of the last strategy switch (zero if there was none) [s]
builtin_interfaces/Time last_switch_stamp
# number of strategy switches since start [-]
uint32 switch_count
# names of the error coordinates of the active strategy, e.g. ["e_front", "e_rear"] for pid,
# ["e_zc", "e_theta"] for geometric (Eq. 37)
string[] error_names
# errors (measured minus reference) in the strategy's own coordinates, units in error_units;
# 0.0 where an error is not defined (fail-safe)
float64[] errors
# units of each entry of errors, e.g. ["m", "m"] or ["m", "rad"]
string[] error_units
# current demands to the inner current loop [A]; 0.0 when the strategy commands voltage directly
# (feedback_decoupling): no NaN leaves the node
float64 current_demand_front
float64 current_demand_rear
# voltage commands published with this status, after limits [V]
float64 voltage_front
float64 voltage_rear
# the strategy's voltage demand exceeded +-V_max and was clipped [-]
bool voltage_saturated_front
bool voltage_saturated_rear
# the controller is in its fail-safe (measurements older than the configured age) [-]
bool failsafe_active
# the measurement of this step was valid and used; false = the estimator predicted [-]
bool measurement_valid
# measurements rejected as invalid or non-finite since start [-]
uint32 invalid_measurements
# measurements declared stale (older than the configured age) since start [-]
uint32 stale_measurements
# estimated state X_v of Eq. 17: [z_e1 m, dz_e1/dt m/s, I_vf A, z_e5 m, dz_e5/dt m/s, I_vb A]
float64[6] state_estimate
# estimated centre-of-mass height z_c (Eq. 32) [m] and pitch theta (Eq. 33) [rad]
float64 z_cm_estimate
float64 pitch_estimate
