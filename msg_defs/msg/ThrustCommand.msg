# Command from the guidance to the plant, answering one VehicleState.
# header.stamp: time the command was issued; header.frame_id: "eci".
std_msgs/Header header

# Engine state commanded at the start of the hold interval.
bool engine_on
# Thrust direction in ECI, unit vector (dimensionless).
geometry_msgs/Vector3 direction_eci
# The engine toggles (on->off or off->on) this many seconds after
# state_stamp; negative = no toggle within the hold interval.
float64 switch_after_s
# Nominal hold interval of this command, seconds (nominally 1.0).
float64 hold_s
# Identifier of the guidance plan this command comes from.
uint32 plan_id
# Stamp of the VehicleState this command answers (simulation time).
builtin_interfaces/Time state_stamp
# Validity flag: the plant ignores invalid commands and keeps the last valid one.
bool valid
