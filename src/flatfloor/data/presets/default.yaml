# preset "default": flatfloor's design on the paper's architecture, for any platform file.
# - TVLQR at 50 Hz with weights from the accuracy wanted (Bryson's rule, scaled to the
#   platform's thrust and wheel: control/weights.py), cancelling the estimated floor
#   push (disturbance feed-forward);
# - the body-frame force and torque allocated to the thrusters the layout has
#   (counter-facing pairs where every thruster has one, bounded least squares otherwise);
# - a wrench-space Sigma-Delta modulator at 50 Hz: one accumulator for the body impulse
#   owed, lone pulses whose torque the wheel counters while they fire (when there is one),
#   mirror-image pulses chosen to unload the wheel, dwell times honoured;
# - the wheel unloaded by the thrusters from 85 % of its speed limit (allocator; the
#   planner keeps it below 70 %);
# - a Kalman filter that also estimates the floor's push (force and torque).
# Tuned on the ESA platform, 40-state circle, flat floor and default map, seed 0
# (docs/tuning.md); checked on other platforms in docs/platforms.md.
description: flatfloor's design - TVLQR 50 Hz (Bryson weights) with floor-push feed-forward, layout-chosen allocation, wrench-space Sigma-Delta, Kalman filter with disturbance states
controller:
  name: tvlqr
  rate_hz: 50
  # Bryson's rule: the error worth one thruster's full thrust. Q_i = 1/tol_i^2,
  # R_j = 1/f_max_j^2 per thruster (control/weights.py). On the ESA platform these are
  # the weights of docs/tuning.md, Q = [15000, 15000, 5000, 20, 20, 250, 0.01] and
  # R = [0.1, 1 x 8], divided by 100 (same gains): hence the digits.
  position_tolerance: 0.08164966    # m      (1/sqrt(150))
  angle_tolerance: 0.1414214        # rad    (1/sqrt(50), 8.1 deg)
  velocity_tolerance: 2.236068      # m/s    (sqrt(5))
  rate_tolerance: 0.6324555         # rad/s  (1/sqrt(2.5))
  # The wheel-speed feedback is the LQR's momentum management (its torque stays with the
  # thrusters, wheel_feedback_torque below): weak, 5x the speed limit, so that it does not
  # fire pulses for a wheel that is far from its limits (the allocator unloads it from
  # 85 %). It was 1.592357 (100 rad/s on ESA's 62.8) before issue 12.
  wheel_speed_tolerance: 5.0        # fraction of the wheel's speed limit
  wheel_cost: 0.0020736             # full wheel torque vs one thruster's full thrust (1.44^2 / 1000)
  disturbance_feedforward: true
  # Re-timing (control/retime.py): beyond 1 cm of along-track error the reference time
  # follows the platform (never backwards, at most 5x the clock when it is ahead), so a
  # platform that slid ahead is not driven back to a point it passed. On a run that
  # goes to plan it never acts (the ideal circle is bit for bit the same).
  retime: true
  # Heading corrections by the wheel: the feedback's torque goes to the wheel, the plan's
  # split between wheel and thrusters is kept (the allocator and the modulator manage
  # the wheel's momentum).
  wheel_feedback_torque: true
allocator:
  name: auto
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
  # Unmodelled forces beyond the floor's push (which the disturbance states take): the
  # pulses' impulse errors. On hardware-like valves a 1 N s pulse is off by about
  # 0.08 N s (thrust spread 5 %, per-pulse noise 3 %, 2 deg misalignment, +-4 ms of
  # valve timing), at 1.5 pulses/s on 221 kg about 5e-4 m/s^2/sqrt(Hz): 0.001 is twice
  # that. At 0.002 (before) the filter followed more of the mocap noise into the
  # velocity: 0.001 tracks closer on the ideal reality (and fires less there) and on the
  # hardware reality (same firings there) (docs/tuning.md, "Firings on the hardware reality").
  accel_noise: 0.001
detector:
  # thruster fault detection: a GLR bank on the momentum residual (estimation/fault_detector.py);
  # on a detection the allocator, modulator and observer reconfigure; an uncounterable
  # stuck-open thruster ends the run in a safe stop (system/fault_response.py)
  name: residual
