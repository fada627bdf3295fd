# Status of the guidance after each solve.
# header.stamp: time the status was issued; header.frame_id: "eci".
std_msgs/Header header

uint8 PHASE_IDLE=0
uint8 PHASE_MANUAL_COAST=1
uint8 PHASE_COAST=2
uint8 PHASE_BURN=3
uint8 PHASE_FINAL_COAST=4
uint8 PHASE_DONE=5
uint8 PHASE_FAULT=6

# One of the PHASE_* constants.
uint8 phase
# True if the last solve converged.
bool converged
# Human-readable reason (convergence message, fault reason, ...).
string reason
# Solver iterations of the last solve.
uint32 iterations
# Wall-clock time of the last solve, milliseconds.
float64 solve_time_ms
# Arc sequence, e.g. "CBC" (C = coast, B = burn).
string sequence
# Name of the target set, e.g. "set3".
string targets
# Planned arcs from the answered state on.
PlannedArc[] arcs

# Predicted entry-interface (EI) conditions.
# Time of EI, seconds relative to the answered state's stamp.
float64 ei_time_s
# Altitude at EI, metres.
float64 ei_altitude_m
# Inertial speed at EI, metres per second.
float64 ei_speed_mps
# Flight-path angle at EI, degrees (negative = descending).
float64 ei_fpa_deg
# Downrange angle at EI, radians.
float64 ei_range_angle_rad
# Crossrange at EI, kilometres.
float64 ei_crossrange_km

# Propellant still to burn, kilograms.
float64 propellant_to_go_kg
# Burn time still to go, seconds.
float64 burn_time_to_go_s
# Identifier of the plan this status describes.
uint32 plan_id
# Stamp of the VehicleState this status answers (simulation time).
builtin_interfaces/Time state_stamp
