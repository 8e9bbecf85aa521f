# Tracking and contour error at one tick (metres).
std_msgs/Header header
# Reference minus measured position, per axis [m]
geometry_msgs/Vector3 tracking_error
# Component of the tracking error normal to the path tangent [m]
geometry_msgs/Vector3 contour_error
# Norm of contour_error [m]
float64 magnitude
