# reality "hardware": a hardware-like ESA platform, drawn per reality seed. Every value
# is a physical effect with a source or a stated assumption: docs/reality.md.
preset: hardware
# thrusters (unit to unit: drawn per thruster)
thrust_error_sigma: 0.05        # 5 % thrust spread (nozzle, valve, regulator tolerances)
direction_error_deg: 2.0        # deg, nozzle/mount misalignment in the plane
thrust_noise: 0.03              # per pulse (valve repeatability)
open_delay: 0.012               # s, solenoid pull-in + line fill
close_delay: 0.008              # s, drop-out
rise_time: 0.005                # s, plenum filling
fall_time: 0.010                # s, plenum venting
valve_spread: 0.3               # each thruster's timing within +-30 % of the means
blowdown: 0.0001                # thrust lost per N s (1 % per 100 N s: regulator droop as the tank empties)
# body
mass_error_sigma: 0.02          # 2 %: gas, cables, batteries off the model
inertia_error_sigma: 0.05       # 5 %: the stack modelled as cylinders (Table 1)
com_offset_sigma: 0.02          # m per axis, centre of mass off the marker frame origin (set by hand)
# reaction wheel
wheel_viscous: 0.0001           # N m s/rad (6 mN m at 600 rpm)
wheel_coulomb: 0.005            # N m
wheel_friction_spread: 0.3
wheel_gain_sigma: 0.03          # motor torque constant
wheel_speed_window: 0.0         # rad/s each way; 0: the model's range. DFKI's REACSA model keeps this wheel in 100-600 rpm one way (26.18 from 350 rpm): not on here, see docs/reality.md
# command path and motion capture
command_latency: 0.02           # s, bus + driver
mocap_latency: 0.01             # s
mocap_dropout_rate: 0.02        # 2 % of frames lost ...
mocap_dropout_burst: 5          # ... in bursts of 5 frames on average
mocap_outlier_rate: 0.001       # 1 frame in 1000 ...
mocap_outlier_position: 0.02    # ... off by 2 cm ...
mocap_outlier_angle: 0.05       # ... and 3 deg
# floor
floor_scale: 1.7               # true relief 0.78 mm (ESA: within 0.8 mm) where the map has 0.46 mm
floor_error: 0.00003            # m rms: the map's measurement error (30 um)
floor_error_length: 0.3         # m correlation length
