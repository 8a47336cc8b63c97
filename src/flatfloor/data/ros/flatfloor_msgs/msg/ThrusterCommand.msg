# Valve states for the platform's thrusters: the modulator's output (topic thrusters_command).
# valves[i] is true while thruster i is to be open; thrusters in the platform file's order.
std_msgs/Header header
bool[] valves
