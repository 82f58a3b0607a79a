# ROS time: seconds and nanoseconds since the epoch of the clock in use.

# Seconds part [s], any int32 value.
int32 sec

# Nanoseconds part [ns], in [0, 1e9).
uint32 nanosec
