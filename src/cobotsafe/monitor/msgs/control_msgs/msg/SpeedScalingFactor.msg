# Scaling of trajectory execution speed: 1.0 runs at the nominal speed, 0.0 pauses.
# Negative values are invalid (consumers must reject them).

float64 factor
