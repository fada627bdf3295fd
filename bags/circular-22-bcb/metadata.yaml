rosbag2_bagfile_information:
  version: 9
  storage_identifier: mcap
  duration:
    nanoseconds: 2574705747993
  starting_time:
    nanoseconds_since_epoch: 0
  message_count: 10302
  topics_with_message_count:
  - topic_metadata:
      name: /clock
      type: rosgraph_msgs/msg/Clock
      serialization_format: cdr
      offered_qos_profiles:
      - history: unknown
        depth: 0
        reliability: reliable
        durability: volatile
        deadline:
          sec: 9223372036
          nsec: 854775807
        lifespan:
          sec: 9223372036
          nsec: 854775807
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_692f7a66e93a3c83e71765d033b60349ba68023a8c689a79e48078bcb5c58564
    message_count: 2575
  - topic_metadata:
      name: /deorbit/entry_interface_report
      type: deorbit_msgs/msg/EntryInterfaceReport
      serialization_format: cdr
      offered_qos_profiles:
      - history: unknown
        depth: 0
        reliability: reliable
        durability: transient_local
        deadline:
          sec: 9223372036
          nsec: 854775807
        lifespan:
          sec: 9223372036
          nsec: 854775807
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_5e6939a0cbfd51069fc24f2ddd523f17eb36cfebb625d785f8fbc16e55a508c5
    message_count: 1
  - topic_metadata:
      name: /deorbit/guidance_status
      type: deorbit_msgs/msg/GuidanceStatus
      serialization_format: cdr
      offered_qos_profiles:
      - history: unknown
        depth: 0
        reliability: reliable
        durability: volatile
        deadline:
          sec: 9223372036
          nsec: 854775807
        lifespan:
          sec: 9223372036
          nsec: 854775807
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_f790fe69cf4afc88a88f797ae4dd002e42d88a5b7269e7671747b4192cb5cea4
    message_count: 2575
  - topic_metadata:
      name: /deorbit/vehicle_state
      type: deorbit_msgs/msg/VehicleState
      serialization_format: cdr
      offered_qos_profiles:
      - history: unknown
        depth: 0
        reliability: reliable
        durability: volatile
        deadline:
          sec: 9223372036
          nsec: 854775807
        lifespan:
          sec: 9223372036
          nsec: 854775807
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_62540a71c69275507d539fe951ab077df98dba052329e98ee691bc0952beeb4e
    message_count: 2575
  - topic_metadata:
      name: /deorbit/guidance_target
      type: deorbit_msgs/msg/GuidanceTarget
      serialization_format: cdr
      offered_qos_profiles:
      - history: unknown
        depth: 0
        reliability: reliable
        durability: transient_local
        deadline:
          sec: 9223372036
          nsec: 854775807
        lifespan:
          sec: 9223372036
          nsec: 854775807
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_24cd5927177f0baa739c9f2b9ce7edd90440089ae54838f4a9298d27e22ee226
    message_count: 1
  - topic_metadata:
      name: /deorbit/thrust_command
      type: deorbit_msgs/msg/ThrustCommand
      serialization_format: cdr
      offered_qos_profiles:
      - history: unknown
        depth: 0
        reliability: reliable
        durability: volatile
        deadline:
          sec: 9223372036
          nsec: 854775807
        lifespan:
          sec: 9223372036
          nsec: 854775807
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_4373b69cf204b35166e0af108a42309207eef46f252e6b3d48ac0e3ec7f5104d
    message_count: 2575
  compression_format: ''
  compression_mode: ''
  relative_file_paths:
  - circular-22-bcb_0.mcap
  files:
  - path: circular-22-bcb_0.mcap
    starting_time:
      nanoseconds_since_epoch: 0
    duration:
      nanoseconds: 2574705747993
    message_count: 10302
  custom_data:
    command: deorbit sim
    case: circular-22
    initial_state: '[1596319.8845680102, -4892650.866554342, 4562961.135505958, 5415.2719307523,
      4486.182522318364, 2915.8299066826708]'
    mass_kg: '95254.38'
    plant_gravity: kepler
    pacing: lockstep
    speed_factor: '1.0'
    step_s: '1.0'
    ros_domain_id: '88'
    namespace: /
    start_s: '0.0'
    guidance_params: '{"ei_constraints.ei_range_max_rad": 3.141592653589793, "ei_constraints.ei_range_min_rad":
      0.0, "ei_constraints.floor_altitude_m": 120000.0, "ei_constraints.min_final_coast_s":
      0.0, "guidance.cold_fallback": "none", "guidance.gravity": "kepler", "guidance.method":
      "indirect", "guidance.mode": "optimal", "guidance.opportunity": "thesis", "guidance.sequence":
      "BCB", "limits.burn_time_max_s": 3000.0, "limits.burn_time_min_s": 1.0, "limits.crossrange_tol_m":
      1000000.0, "limits.first_plan_max_iterations": 100000.0, "limits.first_plan_wall_s":
      300.0, "limits.max_apoapsis_altitude_m": 5000000.0, "limits.resolve_max_iterations":
      5000.0, "limits.resolve_wall_s": 30.0, "limits.search_step_s": 5.0, "profile.crossrange":
      "target", "profile.earth_angle_deg": 351.06, "profile.mu_m3ps2": 398601200000000.0,
      "profile.name": "thesis", "site.lat_deg": 28.615, "site.lon_deg": 23.0, "site.name":
      "custom", "targets.ei_altitude_m": 120000.0, "targets.fpa_deg": -1.0, "targets.gamma_offset_deg":
      -4.5152, "targets.gamma_slope_deg_per_rad": 2.65, "targets.line_c1_mps": 4540.3008,
      "targets.line_c2": -0.6001, "targets.range_angle_rad": 1.3265, "targets.relation_offset_mps":
      7905.728664, "targets.relation_slope_mps_per_deg": 26.086277520000003, "targets.set":
      "set3", "targets.smooth_rad": 0.0, "targets.speed_mps": 7879.5, "targets.speed_offset_ftps":
      25551.0, "targets.speed_slope_ftps_per_rad": 226.8, "targets.theta_hi_rad":
      1.4, "targets.theta_lo_rad": 1.1, "vehicle.dry_mass_kg": 50000.0, "vehicle.isp_s":
      313.0, "vehicle.mass_flow_kgps": 17.02, "vehicle.mass_kg": 95254.38, "vehicle.name":
      "shuttle-oms", "vehicle.thrust_n": 53378.6}'
    package_version: 0.1.0
    git_revision: 34fe801c3beba21cf35cd182927e7fdc7a9dfa3a
    recorded_at_utc: '2026-12-25T01:27:36Z'
  ros_distro: jazzy
