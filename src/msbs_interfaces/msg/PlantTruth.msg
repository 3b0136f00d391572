# Full true state of the simulated vertical plant (topic /msbs/plant/truth). Ground truth for
# analysis only: no controller may subscribe to it.
# Sign conventions: z up positive, 0 m = nominal suspension height; pitch nose up positive.

# stamp: simulated time of this state [s]
std_msgs/Header header
# control step index k [-]
uint64 step
# plant variant integrated: "nonlinear" or "linear"
string variant
# centre-of-mass height z_o (Eq. 5) [m]
float64 z_cm
# pitch angle theta (Eq. 5) [rad]
float64 pitch
# centre-of-mass vertical velocity dz_o/dt [m/s]
float64 z_cm_rate
# pitch rate dtheta/dt [rad/s]
float64 pitch_rate
# front end height z_e1 = z_o + (L_per/2) sin(theta) (Eq. 13) [m]
float64 z_front
# rear end height z_e5 = z_o - (L_per/2) sin(theta) (Eq. 13) [m]
float64 z_rear
# front / rear end vertical velocities [m/s]
float64 z_front_rate
float64 z_rear_rate
# coil-pair currents I_vf, I_vb [A]
float64 current_front
float64 current_rear
# coil-pair voltages applied over the last step, after saturation [V]
float64 voltage_front
float64 voltage_rear
# electromagnetic vertical force of the front pair (1+3) and rear pair (5+7) on the model,
# Eq. 6 summed as in Eq. 9/10 [N], up positive
float64 force_front
float64 force_rear
# force of the mechanical stops on the model at the front / rear end [N], up positive
float64 contact_force_front
float64 contact_force_rear
# aerodynamic lift F_L (Eq. 3) [N], up positive
float64 aero_lift
# aerodynamic pitching moment [N m], nose up positive
float64 aero_pitching_moment
# dynamic pressure of the freestream [Pa]
float64 dynamic_pressure
# front / rear end resting on a mechanical stop [-]
bool contact_front
bool contact_rear
# the command reached the amplifier limit: |u| >= (1 - 1e-6) V_max, i.e. clipped by the plant or
# already clipped to +-V_max by the controller (msbs_core.physics.VOLTAGE_LIMIT_TOLERANCE) [-]
bool voltage_saturated_front
bool voltage_saturated_rear
# the coil current reached the current limit [-]
bool current_limited_front
bool current_limited_rear
# commands that did not arrive in time (real-time mode) since start [-]
uint32 commands_missed
# commands rejected as non-finite or out of range since start [-]
uint32 commands_rejected
# the plant applies its fail-safe output (no command for longer than the fail-safe timeout) [-]
bool failsafe_active
# step of the latest command received (the one applied from the next step on in real-time mode;
# in lockstep the one that advanced the plant to this step) [-]; 0 before the first command
uint64 command_step
# wall time from publishing the measurement of step command_step to receiving that command
# (the loop's round trip: sensor + controller + transport) [s]; -1 before the first command
float64 command_latency
# real-time mode: deadlines of the steady-clock tick served more than one period late (each
# made up by an extra step) since start [-]; 0 in lockstep
uint32 late_ticks
