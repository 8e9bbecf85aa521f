# Command to one axis amplifier. The stamp is that of the measurement it was computed from.
std_msgs/Header header
# Command voltage [V], clamped to the axis command limit: the value the plant applies
float64 effort
# True when the unclamped controller output exceeded the command limit
bool saturated
