# Conditions reached at entry interface (EI), published once by the plant.
# header.stamp: simulation time of EI; header.frame_id: "eci".
std_msgs/Header header

# Simulation time at EI, seconds.
float64 time_s
# Altitude at EI, metres.
float64 altitude_m
# Inertial speed at EI, metres per second.
float64 speed_mps
# Flight-path angle at EI, degrees (negative = descending).
float64 fpa_deg
# Downrange angle at EI, radians.
float64 range_angle_rad
# Crossrange at EI, kilometres.
float64 crossrange_km
# Propellant used in the run, kilograms.
float64 propellant_used_kg
# Total burn time in the run, seconds.
float64 burn_time_s
# Vehicle mass at EI, kilograms.
float64 mass_kg

# Position at EI in ECI, metres.
geometry_msgs/Vector3 position_m
# Velocity at EI in ECI, metres per second.
geometry_msgs/Vector3 velocity_mps

# Name of the case run, e.g. "circular-15".
string case_name
# Number of state intervals in which no valid command arrived in time.
uint32 command_timeouts
# True if EI was reached (false: run ended otherwise).
bool reached

# The command timeouts split by what the engine was doing (they sum to command_timeouts).
uint32 timeouts_burning
uint32 timeouts_coasting
# Answer latency as the plant measures it (a state published to its command taken), over
# answer_count answers; the latencies are NaN when answer_count is 0. Milliseconds of wall time.
uint32 answer_count
float64 answer_latency_median_ms
float64 answer_latency_p99_ms
float64 answer_latency_max_ms
# Lockstep holds for a restarted recorder, one entry each: simulation time held at (s), wall
# seconds held, released by the launcher (false: the hold ran out).
float64[] hold_sim_time_s
float64[] hold_wall_s
bool[] hold_released
# Waits for the recorder's acknowledgements (recorder_window_s > 0): how many, wall seconds in
# all, how many ran out without an acknowledgement.
uint32 recorder_waits
float64 recorder_wait_s
uint32 recorder_waits_late
