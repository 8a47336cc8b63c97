# preset "paper": the paper's design (section 4.2), tuned as the paper describes it.
# TVLQR at low gain (the controller settles where actuation cost balances pose error),
# the thrust clipped to [0, f_max] and modulated by Sigma-Delta at 10 Hz, a standard
# Kalman filter (no disturbance estimate). Values the paper does not give are chosen
# here and marked "assumed".
# The plan and the gains are designed on the model the paper prints, eq. (3)
# (design_model: printed; the planner: "propagated through the system dynamics as in
# equation (3)"):
# "a simplified model that relaxes the binary condition on the thrusters for the planner
# and parts of the tracker", the tracker "computes controls of the simplified model
# online", and eq. (3) is the only model the paper gives (docs/reality.md, "The paper's
# controller"). Its wheel turns the heading I_b/I_w (~260) times as hard as the real one
# and its wheel speed never changes, so the gains hold the heading with the wheel alone,
# under-damped on the real platform, with no wheel-speed feedback.
description: the paper's design - low-gain TVLQR, clip, Sigma-Delta at 10 Hz, standard Kalman filter
planner:
  design_model: printed                        # the paper's eq. (3), as printed
controller:
  name: tvlqr
  rate_hz: 10                                  # assumed (the hardware loop rate)
  # assumed: low weights, so the controller "settles where actuation cost balances pose
  # error" (paper); Q on [x, y, theta, xdot, ydot, thetadot, omega_rw].
  # omega_rw: unused by the printed model (its eq. (3) row is zero: the TVLQR drops the
  # state, gain 0). 1e-9, ~0 as the paper's model implies, if design_model is set back
  # to rigid_body (not 0: that Riccati solution needs the mode weighted).
  # docs/reality.md, "The paper preset's wheel".
  Q: [30.0, 30.0, 0.3, 1.0, 1.0, 0.3, 1.0e-9]
  R: 1.0                                       # assumed: unit weights on [tau, f_0..f_7]
  clip: true
  design_model: printed                        # the paper's eq. (3), as printed
allocator:
  name: clip
modulator:
  name: sigma_delta
  rate_hz: 10
observer:
  name: kalman
  estimate_disturbance: false
  use_velocity: true
