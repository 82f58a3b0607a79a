# State of a set of joints at one time: position [rad or m], velocity [rad/s or m/s], effort
# [N*m or N]. Arrays are parallel to name; any of them may be empty.

std_msgs/Header header

string[] name
float64[] position
float64[] velocity
float64[] effort
