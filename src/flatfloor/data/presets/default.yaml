# preset "default": flatfloor's own design on the paper's architecture.
# - TVLQR at 50 Hz with higher gains than the paper's, cancelling the estimated floor
#   push (disturbance feed-forward);
# - the body-frame force and torque allocated to the counter-facing thruster pairs;
# - a wrench-space Sigma-Delta modulator at 50 Hz: one accumulator for the body impulse
#   owed, lone pulses whose torque the wheel absorbs, dwell times honoured;
# - a Kalman filter that also estimates the floor's push (force and torque).
# Tuned on the 40-state circle, flat floor and default map, seed 0 (docs/tuning.md).
description: flatfloor's design - TVLQR 50 Hz with floor-push feed-forward, pair allocation, wrench-space Sigma-Delta, Kalman filter with disturbance states
controller:
  name: tvlqr
  rate_hz: 50
  # Q on [x, y, theta, xdot, ydot, thetadot, omega_rw]; R on [tau, f_0..f_7]
  Q: [15000.0, 15000.0, 5000.0, 20.0, 20.0, 250.0, 0.01]
  R: [0.1, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]
  disturbance_feedforward: true
allocator:
  name: pairs
modulator:
  name: wrench_sigma_delta
  rate_hz: 50
  threshold: 0.8
  torque_weight: 0.5
  wheel_absorbs_torque: true
observer:
  name: kalman
  estimate_disturbance: true
  use_velocity: true
  accel_noise: 0.002
