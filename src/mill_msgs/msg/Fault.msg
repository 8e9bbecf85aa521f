# A safety trip: the machine goes to its safe state (amplifiers disabled, brake engaged).
std_msgs/Header header
# Axis that tripped ("x", "y", "z"), or "" for a machine-wide fault
string axis
# Machine-readable code, e.g. WATCHDOG, FOLLOWING_ERROR, TRAVEL_LIMIT, NAN_COMMAND, ESTOP
string code
# Human-readable detail
string detail
