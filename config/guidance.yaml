# Guidance node parameters (rclpy parameter-file format).
#   python -m deorbit_guidance.nodes.guidance_node --ros-args --params-file config/guidance.yaml
# Keys are the flat GuidanceConfig parameters (deorbit_guidance/config.py): nested here,
# e.g. targets: {set: ...} is the parameter `targets.set`. Integer values are accepted for
# float parameters (lat_deg: 35). The contract and every parameter: docs/interfaces.md.
# Every key given here is explicit and wins over a preset, whatever its value: to fly a
# named profile/vehicle/site preset, give its `name` and delete its other keys here
# (e.g. profile: {name: "thesis"} alone gives the thesis mu, 351.06 deg and 'target').
# A site name that is not a known site needs lat_deg and lon_deg.
guidance_node:
  ros__parameters:
    use_sim_time: true
    autostart: true            # configure + activate at start (false: a lifecycle manager does)
    adapters:                  # standard-message views (docs/interfaces.md), off by default
      odometry_in: false       # nav_msgs/Odometry (ECI) on deorbit/odometry as the state
      thrust_vector_out: false # geometry_msgs/Vector3Stamped thrust [N] on deorbit/thrust_vector
      plan_path: false         # nav_msgs/Path to EI on deorbit/plan_path (latched)
      plan_path_period_s: 10.0
      diagnostics: false       # diagnostic_msgs/DiagnosticArray on /diagnostics
    vehicle:
      name: "shuttle-oms"
      thrust_n: 53378.6
      mass_flow_kgps: 17.02
      mass_kg: 95254.38
      isp_s: 313.0
      dry_mass_kg: 50000.0
    site:
      name: "ksc"
      lat_deg: 28.615
      lon_deg: -80.694
    profile:
      name: "standard"
      mu_m3ps2: 398600441800000.0
      earth_angle_deg: 0.0
      crossrange: "plane"
    targets:
      set: "set3"
      ei_altitude_m: 120000.0
      speed_mps: 7879.5
      fpa_deg: -1.0
      range_angle_rad: 1.3265
      gamma_slope_deg_per_rad: 2.65
      gamma_offset_deg: -4.5152
      speed_slope_ftps_per_rad: 226.8
      speed_offset_ftps: 25551.0
      theta_lo_rad: 1.1
      theta_hi_rad: 1.4
      smooth_rad: 0.0
      relation_slope_mps_per_deg: 26.086277520000003
      relation_offset_mps: 7905.728664
    guidance:
      sequence: "CBC"
      gravity: "kepler"
    limits:
      crossrange_tol_m: 1000000.0
      burn_time_min_s: 1.0
      burn_time_max_s: 3000.0
      search_step_s: 5.0
    # operational EI constraints (docs/usable_ei.md); the thesis profile's preset is
    # 0.0 / 3.141592653589793 / 0.0 / 120000.0 (no window, a burn may end at EI)
    ei_constraints:
      ei_range_min_rad: 1.1
      ei_range_max_rad: 1.4
      min_final_coast_s: 600.0
      floor_altitude_m: 120000.0
