# A mid-size 12-thruster platform: six mounts on a hexagon, each with a counter-facing
# pair firing tangentially (the ESA platform's scheme on six mounts), and a reaction
# wheel. Not a copy of one lab's vehicle: every number is an assumption (docs/platforms.md).
# Units: SI (kg, m, s, N, rad). Body frame: origin at the centre of mass, x forward.
#
#   Mounts at radius 0.3 m, body angles 0, 60, ..., 300 deg; at each, T(2k) pushes
#   counter-clockwise along the tangent and T(2k+1) clockwise.
name: 12-thruster hexagonal platform (assumed parameters), reaction wheel
mass: 60.0          # kg (assumed)
inertia: 2.7        # kg m^2 about z (assumed: a 0.3 m disc, m r^2 / 2)
thrusters:
  - {name: T0,  position: [ 0.300000,  0.000000], direction: [ 0.000000,  1.000000], force: 2.0}
  - {name: T1,  position: [ 0.300000,  0.000000], direction: [ 0.000000, -1.000000], force: 2.0}
  - {name: T2,  position: [ 0.150000,  0.259808], direction: [-0.866025,  0.500000], force: 2.0}
  - {name: T3,  position: [ 0.150000,  0.259808], direction: [ 0.866025, -0.500000], force: 2.0}
  - {name: T4,  position: [-0.150000,  0.259808], direction: [-0.866025, -0.500000], force: 2.0}
  - {name: T5,  position: [-0.150000,  0.259808], direction: [ 0.866025,  0.500000], force: 2.0}
  - {name: T6,  position: [-0.300000,  0.000000], direction: [ 0.000000, -1.000000], force: 2.0}
  - {name: T7,  position: [-0.300000,  0.000000], direction: [ 0.000000,  1.000000], force: 2.0}
  - {name: T8,  position: [-0.150000, -0.259808], direction: [ 0.866025, -0.500000], force: 2.0}
  - {name: T9,  position: [-0.150000, -0.259808], direction: [-0.866025,  0.500000], force: 2.0}
  - {name: T10, position: [ 0.150000, -0.259808], direction: [ 0.866025,  0.500000], force: 2.0}
  - {name: T11, position: [ 0.150000, -0.259808], direction: [-0.866025, -0.500000], force: 2.0}
reaction_wheel:
  inertia: 0.02     # kg m^2 (assumed)
  max_torque: 0.3   # N m (assumed)
  max_speed: 60.0   # rad/s (assumed)
valves:
  min_on_time: 0.1  # s (assumed, as the ESA platform)
  min_off_time: 0.2 # s
air_bearings:       # three pads at radius 0.2 m (assumed)
  - [ 0.20,   0.0]
  - [-0.10,   0.173205]
  - [-0.10,  -0.173205]
limits:
  speed: 0.3        # m/s (assumed)
  rate: 0.5         # rad/s (assumed)
modules:
  - {name: base, mass: 45.0, inertia: 2.0, height: 0.4, radius: 0.32, color: [0.2, 0.4, 0.8]}
  - {name: top,  mass: 15.0, inertia: 0.7, height: 0.2, radius: 0.32, color: [0.8, 0.5, 0.2]}
