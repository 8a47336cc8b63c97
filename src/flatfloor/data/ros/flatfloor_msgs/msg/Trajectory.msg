# A planned trajectory (topic planned_trajectory): K knots. Between knots the state is the
# cubic Hermite polynomial through (x_k, xdot_k) and the input is linear
# (flatfloor.trajectory.Trajectory). Two equal consecutive times mark a break.
std_msgs/Header header
string name
uint32 nu                 # input dimension: 1 + number of thrusters
float64[] t               # K knot times, s (sim time)
float64[] x               # K x 7 states, row-major, state order as in Estimate
float64[] u               # K x nu inputs [tau, f_0, ...], row-major
float64[] xdot            # K x 7 state derivatives at the knots, row-major
