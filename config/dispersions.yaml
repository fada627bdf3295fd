# Default dispersions of `deorbit montecarlo` (sim_node/dispersions.py reads this file; a campaign
# records the text it used in its campaign.json). Every quantity: a distribution and the source of
# its default. "Reasoned choice" marks a value set from the physics and typical practice, not a
# flight figure of one vehicle. Units are in the names; 1-sigma unless said otherwise.
quantities:
  # --- navigation: initial state error, per axis of the orbit frame (radial, along-track, cross-track)
  navigation.initial.position_radial_m:
    {dist: normal, mean: 0.0, sigma: 20.0,
     source: "reasoned choice: GPS-aided LEO navigation solution, tens of metres per axis (radial best observed)"}
  navigation.initial.position_along_m:
    {dist: normal, mean: 0.0, sigma: 50.0,
     source: "reasoned choice: along-track is the worst-known axis of an orbit estimate (errors grow along-track)"}
  navigation.initial.position_cross_m:
    {dist: normal, mean: 0.0, sigma: 20.0,
     source: "reasoned choice: as radial"}
  navigation.initial.velocity_radial_mps:
    {dist: normal, mean: 0.0, sigma: 0.05,
     source: "reasoned choice: a 0.05 m/s radial velocity error gives ~ 2*0.05*T/(2 pi) ~ 80 m along-track per orbit, consistent with the 50 m above"}
  navigation.initial.velocity_along_mps:
    {dist: normal, mean: 0.0, sigma: 0.02,
     source: "reasoned choice: cm/s GPS velocity solution"}
  navigation.initial.velocity_cross_mps:
    {dist: normal, mean: 0.0, sigma: 0.02,
     source: "reasoned choice: cm/s GPS velocity solution"}
  # --- engine (shuttle-oms: two OMS engines, 53.4 kN, 17.02 kg/s, Isp 313 s)
  engine.thrust_scale:
    {dist: truncnormal, mean: 1.0, sigma: 0.01, low: 0.95, high: 1.05,
     source: "reasoned choice: 1 % (3 % at 3 sigma) thrust repeatability of a pressure-fed storable engine; truncated at 5 %"}
  engine.mass_flow_scale:
    {dist: truncnormal, mean: 1.0, sigma: 0.005, low: 0.975, high: 1.025,
     source: "reasoned choice: 0.5 % mass-flow (hence Isp) repeatability, half the thrust one (Isp is the better-known figure)"}
  engine.pointing_pitch_deg:
    {dist: normal, mean: 0.0, sigma: 0.1,
     source: "reasoned choice: 0.1 deg thrust-vector alignment (gimbal null + structural misalignment)"}
  engine.pointing_yaw_deg:
    {dist: normal, mean: 0.0, sigma: 0.1,
     source: "reasoned choice: as pitch"}
  engine.ignition_delay_s:
    {dist: uniform, low: 0.0, high: 0.4,
     source: "reasoned choice: start transient of a hypergolic engine, a few tenths of a second, uniform"}
  engine.tailoff_impulse_ns:
    {dist: truncnormal, mean: 2700.0, sigma: 900.0, low: 0.0, high: 9000.0,
     source: "reasoned choice: ~0.05 s of full thrust after the cutoff command (53.4 kN x 0.05 s), 33 % 1-sigma; ~0.03 m/s on 95 t"}
  # --- vehicle
  vehicle.initial_mass_delta_kg:
    {dist: normal, mean: 0.0, sigma: 100.0,
     source: "reasoned choice: ~0.1 % of the 95.3 t vehicle (mass-properties knowledge); the guidance sees the nominal mass"}

# the error on each 1 Hz navigated state (per RTN axis, 1-sigma), started from the initial error
navigation_process:
  model: gauss_markov            # bias_noise | gauss_markov | none
  tau_s: 600.0
  position_sigma_m: [10.0, 25.0, 10.0]
  velocity_sigma_mps: [0.02, 0.01, 0.01]
  source: "reasoned choice: a filtered navigation solution whose error is correlated over ~10 min (a first-order Gauss-Markov of half the initial sigmas)"

# The corridor a run must reach to count as a success (errors against the targeting functions
# at the achieved range angle, thesis eqs. 3.100-3.101; limits inclusive).
corridor:
  fpa_err_deg: [-0.1, 0.1]
  speed_err_mps: [-10.0, 10.0]
  range_angle_rad: [1.1, 1.4]
  crossrange_km: [0.0, 1000.0]
  source: "reasoned choice: EI flight-path angle within 0.1 deg and speed within 10 m/s of the Shuttle targeting functions gamma*(Theta), V*(Theta) (eqs. 3.100-3.101); Theta within their fitted domain [1.1, 1.4] rad (shared/design/operational-ei-constraints.md); crossrange within the guidance's 1000 km tolerance (thesis Sec. 4.2)"
