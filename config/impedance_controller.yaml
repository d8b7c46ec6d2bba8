# impedance_controller: desired pose + normal force -> joint impedance set-points.
/**:
  ros__parameters:
    tool: disc                 # must match the mounted tool: disc | pen
    rate: 125.0                # Hz
    world_frame: world
    state_timeout: 0.1         # s without joint_states -> no commands
    start_enabled: true
    stiffness: 1500.0          # the arm's joint stiffness, N m/rad (compliance feedforward)
    admittance_gain: 0.002     # m/(N s): normal offset speed per newton of force error
    approach_speed: 0.01       # m/s, largest normal offset speed
    contact_force: 2.0         # N, contact detected
    release_force: 0.5         # N, contact lost
    ff_ramp_time: 0.3          # s, force reference ramp after contact
    tangential_gain: 4.0       # 1/s, integral on tangential position error
    tangential_deadband: 0.00005  # m
    max_tangential_correction: 0.005  # m
    max_offset: 0.03           # m beyond the desired pose without contact -> FAULT
    max_force: 60.0            # N measured -> FAULT (back off)
    max_speed: 0.25            # m/s commanded TCP speed limit
    max_angular_speed: 1.0     # rad/s
    joint_margin_deg: 3.0      # deg from the joint limits -> FAULT
    retract_speed: 0.02        # m/s back-off in FAULT
