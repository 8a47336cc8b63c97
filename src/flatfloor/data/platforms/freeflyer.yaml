# A small free-flyer like Stanford ASL's (freeflyer2 / "enterprise"): about 12 kg, eight
# thrusters at the corners of a square body, a small reaction wheel. See docs/platforms.md
# for where each number comes from; the ones marked "assumed" are ours.
# Units: SI (kg, m, s, N, rad). Body frame: origin at the centre of mass, x forward.
#
#   Thruster layout, seen from above (arrows: force on the platform). Each side holds
#   two thrusters pushing along that side in opposite directions, one near each
#   corner, so T0/T1, T2/T3, T4/T5, T6/T7 share a line of action (counter-facing pairs
#   for the allocator) and opposite sides together give a pure force:
#
#              T1 -->   y = +0.115   <-- T0
#        T2 |                               ^ T6 ... (x = +0.115: T7 down, T6 up)
#           v                               |
#        T3 ^   x = -0.115                  |
#              T4 -->   y = -0.115   <-- T5
name: small free-flyer (like Stanford ASL's), 8 corner thrusters, small wheel
mass: 12.0          # kg (assumed: the brief's 12 kg; ASL's freeflyer is 15.4-18.1 kg)
inertia: 0.14       # kg m^2 about z (assumed: ASL's 0.184 kg m^2 scaled by mass)
thrusters:          # positions: ASL's freeflyer layout (0.0955 m, 0.1146 m from the centre)
  - {name: T0, position: [ 0.09550,  0.11461], direction: [-1.0,  0.0], force: 0.5}
  - {name: T1, position: [-0.09550,  0.11461], direction: [ 1.0,  0.0], force: 0.5}
  - {name: T2, position: [-0.11461,  0.09550], direction: [ 0.0, -1.0], force: 0.5}
  - {name: T3, position: [-0.11461, -0.09550], direction: [ 0.0,  1.0], force: 0.5}
  - {name: T4, position: [-0.09550, -0.11461], direction: [ 1.0,  0.0], force: 0.5}
  - {name: T5, position: [ 0.09550, -0.11461], direction: [-1.0,  0.0], force: 0.5}
  - {name: T6, position: [ 0.11461, -0.09550], direction: [ 0.0,  1.0], force: 0.5}
  - {name: T7, position: [ 0.11461,  0.09550], direction: [ 0.0, -1.0], force: 0.5}
reaction_wheel:
  inertia: 0.022    # kg m^2 (ASL's calibration: rotor = stack / 6.43)
  max_torque: 0.1   # N m (assumed: a small brushed motor, well below ASL's 0.59 N m stall torque)
  max_speed: 50.0   # rad/s (assumed: about 480 rpm)
valves:
  min_on_time: 0.1  # s (assumed: ASL drives its valves at 10 Hz)
  min_off_time: 0.1 # s (assumed)
air_bearings:       # body frame, m: three pads at radius 0.1 m (assumed), 120 deg apart
  - [ 0.10,    0.0]
  - [-0.05,    0.086603]
  - [-0.05,   -0.086603]
limits:             # planner bounds
  speed: 0.2        # m/s per axis (ASL's hard limit)
  rate: 0.5         # rad/s (assumed)
modules:            # drawing only
  - {name: body, mass: 12.0, inertia: 0.14, height: 0.5, radius: 0.16, color: [0.55, 0.55, 0.6]}
