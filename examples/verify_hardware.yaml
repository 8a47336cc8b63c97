# The default preset on 20 drawn hardware-like platforms (docs/reality.md): the paper's
# straight line and semicircle on the default map, one run seed per platform: 40 runs.
# `flatfloor campaign examples/verify_hardware.yaml --out DIR` (docs/campaigns.md).
# Bounds: issue 12's targets for the hardware reality (p95 e_xy <= 2 cm, e_theta <= 1 deg,
# no wheel saturation, <= 2 firings/s).
name: verify_hardware
scenarios: [line, semicircle]
floors: [default]
presets: [default]
seeds: 0..0
reality: {preset: hardware, seeds: 0..19}
criteria:
  - "e_xy_p95 <= 0.02"
  - "e_theta_deg_max <= 1"
  - "wheel_saturated_s_max <= 0"
  - "firings_per_s_max <= 2"
  - "diverged == 0"
