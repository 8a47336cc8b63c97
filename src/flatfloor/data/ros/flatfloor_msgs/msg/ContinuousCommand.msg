# The controller's continuous input u = [tau, f_0, ..., f_{n-1}] after allocation (topic control).
std_msgs/Header header
float64 wheel_torque      # reaction-wheel motor torque, N m
float64[] thrust          # thrust per thruster, N, platform order
