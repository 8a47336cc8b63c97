"""Sensors: motion-capture pose and velocity, the wheel encoder (paper section 3.1), and
an optional IMU; each a :class:`flatfloor.core.interfaces.Sensor` with its own random
stream, composed by :class:`Sensors` into one :class:`Measurement` per suite period.

Mocap and encoder noise is zero-mean Gaussian (AWGN). Default sigmas (the paper gives
none; FACTS.md, "The facility"):

==================  =========  ==============================================
quantity            sigma      why
==================  =========  ==============================================
position            1 mm       what air-bearing labs quote for their mocap
angle               0.1 deg    idem
linear velocity     5 mm/s     a mocap system's filtered velocity (a raw
                               difference of 1 mm poses at 100 Hz would be
                               0.14 m/s; systems publish smoothed values)
angular velocity    0.3 deg/s  idem, for the yaw rate
wheel speed         0.05 rad/s encoder speed estimate at 100 Hz (~0.5 rpm)
==================  =========  ==============================================

Suite rate: 100 Hz (a typical mocap rate); the IMU model and its sigmas are in
:mod:`flatfloor.sim.sensors.imu` and ``docs/model.md``.
"""

from flatfloor.core.messages import Measurement
from flatfloor.sim.sensors.config import ImuConfig, SensorConfig
from flatfloor.sim.sensors.encoder import Encoder
from flatfloor.sim.sensors.imu import Imu
from flatfloor.sim.sensors.mocap import Mocap
from flatfloor.sim.sensors.quaternion import quaternion_multiply, quaternion_yaw, quaternion_z
from flatfloor.sim.sensors.suite import Sensors

__all__ = [
    "SensorConfig", "ImuConfig", "Measurement", "Sensors", "Mocap", "Encoder", "Imu",
    "quaternion_z", "quaternion_multiply", "quaternion_yaw",
]
