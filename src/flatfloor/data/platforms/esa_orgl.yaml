# The ESA ORGL floating platform: ACROBAT + SATSIM + RECAP (paper, Table 1; FACTS.md).
# Units: SI (kg, m, s, N, rad). Body frame: origin at the centre of mass, x forward.
#
#   Thruster layout, seen from above (arrows: force on the platform):
#
#              T3 -->   (0, r)   <-- T2
#                          |
#      T5 ^                |                ^ T0
#   (-r,0)|----------------+----------------| (r, 0)
#      T4 v                |                v T1
#                          |
#              T6 -->   (0,-r)   <-- T7
#
#   Each of the four mounts holds a counter-facing pair firing tangentially, so a pair
#   gives pure force along one axis (when paired with the opposite mount) or pure torque.
name: ESA ORGL floating platform (ACROBAT + SATSIM + RECAP)
mass: 221.67        # kg, whole stack
inertia: 12.223     # kg m^2 about z, whole stack, rotor included
thrusters:          # position, direction: body frame; force: N while the valve is open
  - {name: T0, position: [ 0.35,  0.00], direction: [ 0.0,  1.0], force: 10.0}
  - {name: T1, position: [ 0.35,  0.00], direction: [ 0.0, -1.0], force: 10.0}
  - {name: T2, position: [ 0.00,  0.35], direction: [-1.0,  0.0], force: 10.0}
  - {name: T3, position: [ 0.00,  0.35], direction: [ 1.0,  0.0], force: 10.0}
  - {name: T4, position: [-0.35,  0.00], direction: [ 0.0, -1.0], force: 10.0}
  - {name: T5, position: [-0.35,  0.00], direction: [ 0.0,  1.0], force: 10.0}
  - {name: T6, position: [ 0.00, -0.35], direction: [ 1.0,  0.0], force: 10.0}
  - {name: T7, position: [ 0.00, -0.35], direction: [-1.0,  0.0], force: 10.0}
reaction_wheel:
  inertia: 0.047    # kg m^2, rotor (Table 1)
  max_torque: 1.44  # N m (public models of this platform)
  max_speed: 62.8   # rad/s relative to the body (600 rpm)
valves:
  min_on_time: 0.1  # s (public models of this platform)
  min_off_time: 0.2 # s
air_bearings:       # body frame, m: three pads at radius 0.25 m (public model), 120 deg apart
  - [ 0.25,    0.0]
  - [-0.125,   0.216506]
  - [-0.125,  -0.216506]
limits:             # planner bounds on velocity (assumption: well above what the 10 N thrusters reach in a 5 s segment)
  speed: 0.5        # m/s per axis
  rate: 1.0         # rad/s
modules:            # drawing only (Table 1, Fig. 1): bottom to top
  - {name: ACROBAT, mass: 154.0, inertia: 10.090, height: 0.625, radius: 0.35, color: [0.15, 0.35, 0.85]}
  - {name: SATSIM,  mass: 50.0,  inertia: 1.416,  height: 0.20,  radius: 0.35, color: [0.15, 0.70, 0.25]}
  - {name: RECAP,   mass: 13.66, inertia: 0.67,   height: 0.20,  radius: 0.35, color: [0.85, 0.20, 0.15]}
