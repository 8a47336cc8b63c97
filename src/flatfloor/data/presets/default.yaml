# preset "default": flatfloor's own design on the paper's architecture.
# Higher-gain TVLQR at 50 Hz; the Kalman filter also estimates the floor's push, which
# the controller cancels; the body-frame force and torque are allocated to the
# counter-facing thruster pairs before Sigma-Delta modulation (FACTS.md, prototype).
description: flatfloor's design - TVLQR at 50 Hz with floor-push feed-forward, pair allocation, Sigma-Delta at 50 Hz, Kalman filter with disturbance states
controller:
  name: tvlqr
  rate_hz: 50
  Q: [20000.0, 20000.0, 2000.0, 2000.0, 2000.0, 100.0, 0.01]
  R: [1.0, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1]
  disturbance_feedforward: true
allocator:
  name: pairs
modulator:
  name: sigma_delta
  rate_hz: 50
  pairs: true
observer:
  name: kalman
  estimate_disturbance: true
  use_velocity: true
