# A wheel-less 8-thruster platform, of the kind SpaceR (University of Luxembourg) flies
# in its Zero-G lab and simulates in RANS/DRIFT: thrusters only, heading held by the
# thrusters. The layout and numbers are assumptions (docs/platforms.md), chosen so that
# no two thrusters share a line of action: the allocator then solves a bounded
# least-squares problem instead of using pairs.
# Units: SI (kg, m, s, N, rad). Body frame: origin at the centre of mass, x forward.
#
#   Four mounts on a 0.5 m x 0.4 m diamond, (+-0.25, 0) and (0, +-0.2); each holds two
#   thrusters splayed +-45 deg from the tangent, the mounts on x turning the body
#   counter-clockwise and those on y clockwise.
name: wheel-less 8-thruster platform (assumed parameters)
mass: 25.0          # kg (assumed)
inertia: 0.75       # kg m^2 about z (assumed)
thrusters:
  - {name: T0, position: [ 0.25,  0.00], direction: [ 0.707107,  0.707107], force: 1.0}
  - {name: T1, position: [ 0.25,  0.00], direction: [-0.707107,  0.707107], force: 1.0}
  - {name: T2, position: [ 0.00,  0.20], direction: [ 0.707107,  0.707107], force: 1.0}
  - {name: T3, position: [ 0.00,  0.20], direction: [ 0.707107, -0.707107], force: 1.0}
  - {name: T4, position: [-0.25,  0.00], direction: [-0.707107, -0.707107], force: 1.0}
  - {name: T5, position: [-0.25,  0.00], direction: [ 0.707107, -0.707107], force: 1.0}
  - {name: T6, position: [ 0.00, -0.20], direction: [-0.707107, -0.707107], force: 1.0}
  - {name: T7, position: [ 0.00, -0.20], direction: [-0.707107,  0.707107], force: 1.0}
valves:
  min_on_time: 0.1  # s (assumed)
  min_off_time: 0.1 # s (assumed)
air_bearings:       # three pads at radius 0.15 m (assumed)
  - [ 0.15,   0.0]
  - [-0.075,  0.129904]
  - [-0.075, -0.129904]
limits:
  speed: 0.3        # m/s (assumed)
  rate: 0.5         # rad/s (assumed)
modules:
  - {name: body, mass: 25.0, inertia: 0.75, height: 0.5, radius: 0.27, color: [0.3, 0.6, 0.4]}
