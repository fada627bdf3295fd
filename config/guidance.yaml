# Guidance node parameters (rclpy parameter-file format), generated from their declarations
# (config.PARAMETERS, nodes/params.py NODE_PARAMETERS) by `python -m deorbit_guidance.nodes.params`.
#   python -m deorbit_guidance.nodes.guidance_node --ros-args --params-file config/guidance.yaml
# Nested here, e.g. targets: {set: ...} is the parameter `targets.set`. Integer values are
# accepted for float parameters (lat_deg: 35). The contract and every parameter: docs/interfaces.md.
# Every key given here is explicit and wins over a preset, whatever its value: to fly a
# named profile/vehicle/site preset, copy this file, give its `name` and delete its other keys
# (e.g. profile: {name: "thesis"} alone gives the thesis mu, 351.06 deg and 'target'; delete
# ei_constraints and guidance.opportunity too for the thesis's presets of those).
# A site name that is not a known site needs lat_deg and lon_deg.
guidance_node:
  ros__parameters:
    use_sim_time: true
    autostart: true  # configure and activate at start (false: a lifecycle manager does, e.g. `deorbit sim`)
    checkpoint_path: ""  # file that keeps the current plan for a restarted node to resume ('' = none)
    adapters:
      odometry_in: false  # accept nav_msgs/Odometry (ECI) on deorbit/odometry as the state
      thrust_vector_out: false  # publish the thrust [N, ECI] as geometry_msgs/Vector3Stamped on deorbit/thrust_vector
      plan_path: false  # publish the predicted trajectory to EI as nav_msgs/Path on deorbit/plan_path (latched)
      diagnostics: false  # publish diagnostic_msgs/DiagnosticArray on /diagnostics
      plan_path_period_s: 10.0  # nav_msgs/Path: at most one per this much simulation time [s]; in [0, 100000]
    vehicle:
      name: "shuttle-oms"  # vehicle preset (shuttle-oms) or a custom name; alone it selects the preset
      thrust_n: 53378.6  # engine thrust [N]; in [1e-06, 1000000000]
      mass_flow_kgps: 17.02  # engine mass flow: the mass model (m = m0 - mass_flow x burn time) [kg/s]; in [1e-09, 1000000]
      mass_kg: 95254.38  # initial (largest accepted) mass [kg]; in [1e-06, 1000000000]
      isp_s: 313.0  # specific impulse: reported delta-V only, not the mass model [s]; in [1e-06, 100000]
      dry_mass_kg: 50000.0  # dry mass: burning stops there [kg]; in [0, 1000000000]
    site:
      name: "ksc"  # landing site (ksc); an unknown name needs lat_deg and lon_deg
      lat_deg: 28.615  # landing site geodetic latitude [deg]; in [-90, 90]
      lon_deg: -80.694  # landing site east longitude [deg]; in [-180, 360]
    profile:
      name: "standard"  # conventions preset (standard, thesis); alone it selects the preset
      mu_m3ps2: 398600441800000.0  # gravitational parameter of the guidance [m^3/s^2]; in [1e+13, 1e+15]
      earth_angle_deg: 0.0  # Greenwich sidereal angle at stamp 0 [deg]; in [-360, 360]
      crossrange: "plane"  # crossrange definition at EI (docs/conventions.md); one of plane, target
    targets:
      set: "set3"  # EI target set (docs/targets.md); one of set1, set2, set3, set4, set5, line
      ei_altitude_m: 120000.0  # EI altitude above R_ref [m]; in [1, 1000000]
      speed_mps: 7879.5  # set5: EI inertial speed [m/s]; in [1000, 12000]
      fpa_deg: -1.0  # set5: EI flight-path angle [deg]; in [-90, 90]
      range_angle_rad: 1.3265  # set2/set4: EI range angle [rad]; in [0, 6.283185307]
      gamma_slope_deg_per_rad: 2.65  # targeting function: flight-path-angle slope [deg/rad]
      gamma_offset_deg: -4.5152  # targeting function: flight-path-angle offset [deg]
      speed_slope_ftps_per_rad: 226.8  # targeting function: speed slope [ft/s/rad]
      speed_offset_ftps: 25551.0  # targeting function: speed offset [ft/s]
      theta_lo_rad: 1.1  # targeting functions: constant below this range angle [rad]
      theta_hi_rad: 1.4  # targeting functions: constant above this range angle [rad]
      smooth_rad: 0.0  # targeting functions: half-width of the blended kinks (0 = sharp) [rad]
      relation_slope_mps_per_deg: 26.086277520000003  # set2/set3: speed-FPA relation slope [m/s/deg]
      relation_offset_mps: 7905.728664  # set2/set3: speed-FPA relation offset [m/s]
      line_c1_mps: 4540.3008  # line: EI target line constant [m/s]
      line_c2: -0.6001  # line: EI target line slope
    guidance:
      sequence: "CBC"  # burn/coast arc sequence (auto: the outer loop chooses); one of BC, CBC, BCB, BCBC, auto
      gravity: "kepler"  # gravity model the guidance plans with; one of kepler, j2
      mode: "optimal"  # optimal guidance or Shuttle-style targeting; one of optimal, shuttle
      method: "indirect"  # optimal solver: multiple shooting or SOCP (docs/convex.md); one of indirect, convex
      cold_fallback: "none"  # fallback of a failed indirect cold start (docs/convex.md); one of none, convex
      opportunity: "cheapest"  # which pass over the site is flown (docs/opportunities.md); default the profile's (cheapest standard, thesis thesis); one of thesis, cheapest, earliest, index:N (N >= 0), not_before:T (T s of sim time)
    limits:
      crossrange_tol_m: 1000000.0  # acceptable crossrange at EI [m]; in [0.001, 100000000]
      burn_time_min_s: 1.0  # shortest admissible burn: a first plan with a shorter one is refused (FAULT) [s]; in [1e-06, 100000]
      burn_time_max_s: 3000.0  # longest admissible burn [s]; in [1e-06, 100000]
      search_step_s: 5.0  # manual-coast search step [s]; in [0.001, 100000]
      max_apoapsis_altitude_m: 5000000.0  # a state whose apoapsis altitude is above this is refused (FAULT) [m]; in [1, 1000000000]
      first_plan_wall_s: 300.0  # wall-clock budget of the first plan (outer loop) [s]; in [0.001, 1000000]
      first_plan_max_iterations: 100000.0  # iteration (Jacobian evaluation) budget of the first plan; in [1, 1000000000]
      resolve_wall_s: 30.0  # wall-clock budget of one re-solve [s]; in [0.001, 1000000]
      resolve_max_iterations: 5000.0  # iteration budget of one re-solve; in [1, 1000000000]
    ei_constraints:
      ei_range_min_rad: 1.1  # EI range window, lower bound (docs/usable_ei.md) [rad]; in [0, 3.141592654]
      ei_range_max_rad: 1.4  # EI range window, upper bound [rad]; in [0, 3.141592654]
      min_final_coast_s: 600.0  # engine off at least this long before EI [s]; in [0, 100000]
      floor_altitude_m: 120000.0  # no arc below this altitude before EI [m]; in [0, 1000000]
