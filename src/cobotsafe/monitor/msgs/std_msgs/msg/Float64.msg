# One 64-bit float (deprecated in std_msgs since Foxy, still the common fallback).

float64 data
