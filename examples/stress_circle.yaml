# The 40-state circle under stress (after FACTS.md's prototype test): the floor pushes
# twice as hard as the map says, every thruster is off its nominal thrust by a fixed
# few per cent (drawn once with numpy.random.default_rng(7), sigma 5 %) and every pulse
# by another 5 % at random, commands act 20 ms late, the platform is 10 % heavier than
# the model, and the sensors are three times noisier than the defaults.
#
#   flatfloor run examples/stress_circle.yaml --out runs/stress
#   flatfloor run examples/stress_circle.yaml --preset paper --out runs/stress-paper
scenario: circle
floor: default
reality:                      # the true platform (docs/reality.md): fixed errors, nothing drawn
  floor_scale: 2.0
  thrust_error: [0.0, 0.015, -0.014, -0.045, -0.023, -0.05, 0.003, 0.067]
  thrust_noise: 0.05
  mass_error: 0.1
  command_latency: 0.02       # s
sensors:
  sigma_position: 0.003      # m
  sigma_angle: 0.005236      # rad (0.3 deg)
  sigma_velocity: 0.015      # m/s
  sigma_rate: 0.015708       # rad/s (0.9 deg/s)
  sigma_wheel: 0.15          # rad/s
