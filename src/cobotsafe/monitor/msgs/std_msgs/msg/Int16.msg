# One 16-bit signed integer (deprecated in std_msgs since Foxy; CNR's speed override uses it).

int16 data
