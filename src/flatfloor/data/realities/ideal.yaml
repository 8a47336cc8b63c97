# reality "ideal": the plant is the model itself (every effect off). The default.
preset: ideal
