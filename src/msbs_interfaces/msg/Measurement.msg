# Vertical positions of the model's two ends and the two coil-pair currents, as measured by
# the CCD line-array sensors and current sensors (topic /msbs/sensor/measurement), or the plant's
# clean (true) values in the same form (topic /msbs/plant/measurement).
# Sign conventions: z is vertical, up positive; 0 m is the nominal suspension height.

# stamp: sample time in simulated time (the /clock of the plant) [s]; frame_id unused.
std_msgs/Header header
# control step index k of this sample [-]
uint64 step
# front end vertical position z_e1 (Eq. 13/17, x1) [m]
float64 z_front
# rear end vertical position z_e5 (Eq. 13/17, x4) [m]
float64 z_rear
# front coil-pair current I_vf, electromagnets 1+3 (Eq. 17, x3) [A]
float64 current_front
# rear coil-pair current I_vb, electromagnets 5+7 (Eq. 17, x6) [A]
float64 current_rear
# per-field validity: false = out of field of view, dropout or sensor fault; the value is then
# not to be used (it may be NaN) [-]
bool z_front_valid
bool z_rear_valid
bool current_front_valid
bool current_rear_valid
