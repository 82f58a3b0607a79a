# Metadata of stamped data: acquisition time and coordinate frame.

# Time stamp (seconds and nanoseconds).
builtin_interfaces/Time stamp

# Frame the data is expressed in.
string frame_id
