# impedance_controller: desired pose + normal force -> joint impedance set-points.
# Every number is range-checked (the range is in each parameter's description); a value out of
# range, or a combination the law refuses (e.g. release_force >= contact_force), is refused at
# start-up and at run time (SetParameters). See docs/faults.md for the watchdogs and limits.
/**:
  ros__parameters:
    tool: disc                 # must match the mounted tool: disc | pen (read-only)
    rate: 125.0                # Hz (read-only)
    tick_source: joint_states  # joint_states: a cycle each time their stamps advanced by 1/rate
                               # (keeps step with the driver's clock, e.g. a slowed simulation);
                               # timer: the wall clock (read-only)
    legacy_io: false           # true: inputs as rclpy messages, one executor callback each (for comparison
                               # in geo-dmp bench cell; read-only)
    lockstep: false            # true: lockstep simulation, the cycle waits for its inputs, watchdogs on
                               # simulated time (read-only)
    lockstep_wait: 0.3         # lockstep: wall s a cycle waits for its set-point [0.05, 30] (read-only)
    thread_priority: 45        # SCHED_FIFO priority of the control thread where permitted [0, 99]
                               # (0 = normal scheduling; read-only)
    world_frame: world         # frame_id required on grind/desired_pose (read-only)
    tool_frame: ""             # frame_id accepted on grind/desired_wrench besides "tool";
                               # "" = the mounted tool's TCP frame (tool_disc_tcp / tool_pen_tcp)
    sensor_frame: ft_sensor    # frame_id required on the wrench (read-only; a driver profile sets it)
    # -- the driver (read-only; a driver profile, config/profiles/NAME.yaml, given after this
    # file sets them: see docs/real_arm.md; the defaults are this package's own topics)
    driver_profile: default    # name of the driver profile
    joint_states_topic: joint_states
    wrench_topic: ft_sensor/wrench
    command_topic: joint_commands
    command_type: joint_state  # joint_state (sensor_msgs/JointState) | float64_multi_array
                               # (std_msgs/Float64MultiArray, 7 positions in driver_joint_names order)
    driver_joint_names: [""]   # the driver's 7 joint names in chain order ([""] = the model's)
    sensor_frame_is: ""        # the robot model's frame that sensor_frame is ("" = the same name)
    wrench_sign: 1.0           # 1: the wrench the environment exerts on the tool; -1: the opposite
    force_estimate: false      # true: the wrench is estimated from joint torques (docs/real_arm.md):
                               # bias captured before contact, the driver's dead zone undone (read-only)
    estimate_threshold: [2.0, 2.0, 2.0, 0.5, 0.5, 0.5]  # force_estimate: the driver's dead zone, N and N m
    estimate_bias_time: 0.2    # force_estimate: bias capture time constant, s
    estimate_settle: 0.5       # force_estimate: s with no force asked before the bias is captured again
    estimate_lag: 0.0          # force_estimate: lead against the estimate's filter, s (0 = off)
    start_enabled: true
    diagnostics_period: 1.0    # s between diagnostics messages (read-only)
    marker_rate: 25.0          # Hz of grind/tool_markers (tool + measured force arrow, for viewers),
                               # every round(rate / marker_rate)-th cycle after its command; 0 = off
    # -- control law
    stiffness: 1500.0          # the arm's joint stiffness, N m/rad (compliance feedforward)
    admittance_gain: 0.002     # m/(N s): normal offset speed per newton of force error
    approach_speed: 0.01       # m/s, largest normal offset speed
    contact_force: 2.0         # N, contact detected
    release_force: 0.5         # N, contact lost
    ff_ramp_time: 0.3          # s, force reference ramp after contact
    tangential_gain: 4.0       # 1/s, integral on tangential position error
    tangential_deadband: 0.00005  # m
    max_tangential_correction: 0.005  # m
    # Fixed in the law (robot/control_law.py LawParams, not node parameters yet): the measured
    # reaction across the tool axis (a contact normal off the axis: the pen on the chamfer,
    # 0.58 fn) is fed forward with the force reference (lateral_ff_gain 1, low-pass 0.04 s,
    # at most 1 N per N of fn, friction along the sliding velocity left out, held below
    # 2 mm/s), and contact counts as lost only after 24 ms below release_force (release_time).
    # -- limits (breaking one starts a safe retract, latched until ~/reset_fault or ~/enable)
    max_offset: 0.03           # m beyond the desired pose without contact -> retract
    max_force: 60.0            # N measured -> retract; desired forces must be below it
    max_speed: 0.25            # m/s commanded TCP speed limit (clipped, no fault)
    max_angular_speed: 1.0     # rad/s (clipped, no fault)
    max_cartesian_speed: 0.5   # m/s measured TCP speed or desired-pose stream speed -> retract
    joint_margin_deg: 3.0      # deg from the joint limits -> retract
    retract_speed: 0.05        # m/s lift-off speed along -z_tool
    retract_ramp_time: 0.03    # s to ramp the pressing force out
    lift_distance: 0.01        # m lifted along -z_tool
    # -- watchdogs
    sensor_timeout: 0.05       # s without joint_states or ft_sensor/wrench -> stop commanding
    sensor_recovery: 0.5       # s: a shorter sensor gap is ridden through, a longer one latches
    setpoint_timeout: 0.05     # s without set-points (after a stream) -> retract if pressing, else hold
    confirm_ticks: 2           # cycles a watchdog condition must hold before it acts (integer)
    # -- input checks (rejected messages are counted on diagnostics and ~/status)
    max_stamp_age: 0.5         # s, largest |now - header stamp| (stamp 0 = unstamped, accepted)
    quaternion_tol: 0.001      # largest |norm - 1| of a desired orientation
    max_jump: 0.05             # m, largest step of the desired position from the last accepted
    max_jump_angle_deg: 20.0   # deg, largest step of the desired orientation
    workspace_min: [0.2, -0.6, 0.1]   # world box the desired positions must lie in, m
    workspace_max: [1.0, 0.6, 1.0]
