# preset "paper": the paper's design (section 4.2), tuned as the paper describes it.
# TVLQR at low gain (the controller settles where actuation cost balances pose error),
# the thrust clipped to [0, f_max] and modulated by Sigma-Delta at 10 Hz, a standard
# Kalman filter (no disturbance estimate). Values the paper does not give are chosen
# here and marked "assumed".
description: the paper's design - low-gain TVLQR, clip, Sigma-Delta at 10 Hz, standard Kalman filter
controller:
  name: tvlqr
  rate_hz: 10                                  # assumed (the hardware loop rate)
  # assumed: low weights, so the controller "settles where actuation cost balances pose
  # error" (paper); Q on [x, y, theta, xdot, ydot, thetadot, omega_rw].
  # omega_rw: ~0, from the paper. Its model (eq. 3) has a zero row for omega_rw, so its
  # TVLQR has no wheel-speed feedback whatever the weight: the wheel takes its share of
  # the heading torque without regard to its speed, and saturates when torque builds up
  # (the paper: "the RW saturates on both ends", then "a large limit cycle of the
  # orientation control using the thrusters"). 1e-9, not 0: the Riccati solution at the
  # plan's end needs the mode weighted; its feedback is 1 mN m at 50 rad/s.
  # docs/reality.md, "The paper preset's wheel".
  Q: [30.0, 30.0, 0.3, 1.0, 1.0, 0.3, 1.0e-9]
  R: 1.0                                       # assumed: unit weights on [tau, f_0..f_7]
  clip: true
allocator:
  name: clip
modulator:
  name: sigma_delta
  rate_hz: 10
observer:
  name: kalman
  estimate_disturbance: false
  use_velocity: true
