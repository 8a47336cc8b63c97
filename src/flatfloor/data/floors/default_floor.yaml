# Synthetic DEM of the ESA ORGL flat floor (the measured map is not public).
# Made by scripts/make_default_floor.py; do not edit by hand, re-run the script.
# Grayscale 16-bit PNG, 513 x 513 px, 2 cm/px; image row 0 is the largest y.
image: default_floor.png
size: [10.24, 10.24]
height_range: [0.0, 0.0008]
origin: [-5.12, -5.12]
floor_area: [-2.4, 2.4, -4.5, 4.5]
description: 'Synthetic ORGL floor: paper landmarks (max near (1.75, 1.5), minimum
  near (0.5, 1.5), steep minimum near (0, 2)), seeded undulation and roughness; medium
  height off the floor.'
generator:
  script: scripts/make_default_floor.py
  seed: 20240513
  variant: default
  relief_mm: 0.8
  circle:
    centre: [0.5, 2.0]
    radius: 0.5
    heading: 0.0
  push_rms_N: 0.5534
  push_max_N: 1.1283
  torque_rms_Nm: 0.0693
  landmarks:
    local_maximum_near_1.75_1.5: [1.7, 1.44]
    minimum_near_0.5_1.5: [0.46, 1.52]
    minimum_near_0_2: [-0.02, 2.02]
