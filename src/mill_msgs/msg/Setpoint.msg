# Reference sample of the path at one control tick (REP 103: metres, seconds).
std_msgs/Header header
# Desired position [m]
geometry_msgs/Point position
# Desired velocity [m/s]
geometry_msgs/Vector3 velocity
# Desired acceleration [m/s^2]
geometry_msgs/Vector3 acceleration
# Unit path tangent [-], defined also where the speed is zero
geometry_msgs/Vector3 tangent
