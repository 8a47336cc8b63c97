# The controller's continuous input u = [tau, f_0, ..., f_{n-1}] after allocation (topic control).
std_msgs/Header header
float64 wheel_torque      # reaction-wheel motor torque, N m
float64[] thrust          # thrust per thruster, N, platform order
# The thrusters' health the input was allocated for, for the modulator (empty: all healthy); see Estimate.msg
float64[] thruster_efficiency
bool[] thruster_stuck_open
