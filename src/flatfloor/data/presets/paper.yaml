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
  # error" (paper); Q on [x, y, theta, xdot, ydot, thetadot, omega_rw], wheel nearly free
  Q: [30.0, 30.0, 0.3, 1.0, 1.0, 0.3, 0.001]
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
