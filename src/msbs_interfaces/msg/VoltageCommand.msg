# Coil-pair voltage commands from the controller to the plant (topic /msbs/controller/command).

# stamp: stamp of the measurement this command answers (simulated time) [s]
std_msgs/Header header
# control step index k of the measurement this command answers [-]
uint64 step
# front coil-pair voltage u_vf, electromagnets 1+3 (Eq. 15) [V]
float64 voltage_front
# rear coil-pair voltage u_vb, electromagnets 5+7 (Eq. 16) [V]
float64 voltage_rear
