# What the guidance flies to, published (reliable, transient-local: latched) whenever it fixes
# or re-fixes its target, so a plant can report range angle and crossrange at EI exactly as the
# guidance measures them (deorbit_guidance.solution.ei_conditions).
# header.stamp: stamp of the VehicleState the target was fixed at; header.frame_id: "eci".
std_msgs/Header header

# Targeted point 1_HAC (orbit plane / site latitude circle intersection), ECI unit vector.
geometry_msgs/Vector3 target_unit_eci
# Arc sequence flown, e.g. "CBC" (resolved when guidance.sequence is "auto").
string sequence
# Target set name, e.g. "set3".
string targets
# Landing site: name, geodetic latitude [deg], east longitude [deg] (spherical Earth).
string site_name
float64 site_lat_deg
float64 site_lon_deg
# Greenwich sidereal angle at stamp 0 [deg] (the stamps' epoch), Earth rate [rad/s].
float64 earth_angle_deg
float64 omega_earth_radps
# Reference radius R_ref [m] and EI altitude above it [m]: EI is at |r| = R_ref + ei_altitude_m.
float64 r_ref_m
float64 ei_altitude_m
# Gravitational parameter of the guidance model [m^3/s^2].
float64 mu_m3ps2
# Crossrange definition: "plane" (site's angle from the orbit plane) or "target" (thesis).
string crossrange
# Profile name ("standard", "thesis", ...).
string profile
# Identifier of the plan that fixed the target.
uint32 plan_id
