# A set of N-dimensional points as a binary blob whose layout "fields" describes.
# Unordered clouds have height 1 and width = number of points.

# Acquisition time and coordinate frame of the points.
std_msgs/Header header

# 2-D structure: height rows of width points.
uint32 height
uint32 width

# Channels of a point and their layout in data.
PointField[] fields

bool    is_bigendian # byte order of data
uint32  point_step   # bytes per point
uint32  row_step     # bytes per row
uint8[] data         # row_step * height bytes

bool is_dense        # true if no point is invalid
