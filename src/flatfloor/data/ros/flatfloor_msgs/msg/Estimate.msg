# The observer's estimate (topic estimate), in flatfloor's state order and exact doubles
# (theta unwrapped). Topic odom carries the same as nav_msgs/Odometry for standard tools.
std_msgs/Header header
float64[7] state          # [x, y, theta, xdot, ydot, thetadot, omega_rw]: m, m, rad, m/s, m/s, rad/s, rad/s; world frame
float64[49] covariance    # 7 x 7 covariance of state, row-major
float64[3] disturbance    # estimated external wrench [F_x, F_y, M_z]: N, N, N m; world frame
# The thrusters' health the fault detector believes (empty: every thruster as the platform file states it)
float64[] thruster_efficiency   # share of its nominal thrust each thruster gives when opened (0: stuck closed)
bool[] thruster_stuck_open      # the valve is open whatever the command
# A safe stop under way (empty: none): [t_start, t_end, x_start (7)], the state estimated when it
# began (whose pose is held at rest) and the time it ends the run (s; flatfloor.system.fault_response)
float64[] safe_stop
