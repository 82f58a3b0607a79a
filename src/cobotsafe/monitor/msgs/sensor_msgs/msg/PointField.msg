# One channel of a PointCloud2 point: name, byte offset, datatype and count.
uint8 INT8    = 1
uint8 UINT8   = 2
uint8 INT16   = 3
uint8 UINT16  = 4
uint8 INT32   = 5
uint8 UINT32  = 6
uint8 FLOAT32 = 7
uint8 FLOAT64 = 8

string name      # channel name (x, y, z, label, ...)
uint32 offset    # byte offset in the point
uint8  datatype  # one of the constants above
uint32 count     # number of elements of the channel
