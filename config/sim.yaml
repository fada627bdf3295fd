# Sim node parameters (rclpy parameter-file format).
#   python -m sim_node.node --ros-args --params-file config/sim.yaml
sim_node:
  ros__parameters:
    case: "circular-15"          # deorbit_guidance.cases; ignored when initial_state has 6 values
    initial_state: [0.0]         # [x, y, z (m), vx, vy, vz (m/s)] ECI at t = 0; [0.0] = use the case
    mass_kg: 0.0                 # initial mass (kg); 0.0 = vehicle default
    vehicle: "shuttle-oms"
    plant:
      gravity: "kepler"          # kepler | j2 | j2j3j4
      mu_m3ps2: 398600441800000.0
    pacing: "lockstep"           # lockstep | realtime
    speed_factor: 1.0            # realtime: simulated seconds per wall second
    command_timeout_s: 10.0      # lockstep: wall seconds to wait for the answer to a state
    step_s: 1.0                  # state / command period (s of simulated time)
    max_time_s: 86400.0          # stop (EI not reached) after this much simulated time
    startup_timeout_s: 60.0      # wall seconds to wait for the guidance to match
    min_state_subscribers: 1     # 2 when a recorder must see the first state
    hold_for_recorder: false     # lockstep: true = do not advance until false again (set by `deorbit sim --respawn` while a dead recorder restarts)
