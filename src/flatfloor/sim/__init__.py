"""The simulated world: plant backends, actuators and sensors."""
