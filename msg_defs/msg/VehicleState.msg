# Vehicle state published by the plant (simulator) to the guidance.
# header.stamp: simulation time of this state; header.frame_id: "eci"
# (Earth-centred inertial frame).
std_msgs/Header header

# Position in ECI, metres.
geometry_msgs/Vector3 position_m
# Velocity in ECI, metres per second.
geometry_msgs/Vector3 velocity_mps
# Current total vehicle mass, kilograms.
float64 mass_kg
# True while the engine is firing: at header.stamp, i.e. at the end of the step that
# reached this state (before the plant applies the command answering it).
bool engine_on
# Current thrust magnitude, newtons (0 when the engine is off); must equal the
# guidance's vehicle.thrust_n (docs/interfaces.md).
float64 thrust_n
# Monotonic counter of published states.
uint32 sequence
