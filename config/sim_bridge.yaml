# sim_bridge: the MuJoCo iiwa 14 cell. Units: SI (m, rad, N, N m, s).
/**:
  ros__parameters:
    part: gentle              # gentle | curved | ridge | chamfer
    tool: disc                # disc (surfaces) | pen (chamfer)
    rate: 1000.0              # physics and joint_states/ft_sensor rate, Hz
    pace_to_wall_time: true   # false: run as fast as possible
    tool_pose_divider: 8      # sim/tool_pose every N physics steps (125 Hz)
    rtf_report_period: 5.0    # s between real-time-factor reports
    stiffness: 1500.0         # joint impedance stiffness K, N m/rad
    damping_ratio: 0.7        # D_i = 2 zeta sqrt(K M_ii)
    ft_noise_force: 0.0       # F/T noise standard deviation, N
    ft_noise_torque: 0.0      # F/T noise standard deviation, N m
    seed: 0
    start_where: [0.6, 0.0]   # start above world (x, y) of a surface, or [phi_rad] on the chamfer
    start_clearance: 0.02     # m above the part along its normal
    # initial_joints: [...]   # 7 joint positions, rad, to start at instead of start_where (not set by
                              # default; scripts/cell_up.sh sets it above the first demonstration pass)
    world_frame: world
    command_timeout: 0.5      # s without joint_commands -> hold the measured joints (0: keep the last set-point)
    command_ramp: 0.008       # s: each joint command is reached by a linear ramp this long, as a drive
                              # interpolates its controller (one 125 Hz cycle; 0: applied whole, a staircase)
    legacy_io: false          # true: message objects, one executor callback per command (for comparison)
    lockstep: false           # true: every lockstep_steps steps wait for the controller's command (sim time)
    lockstep_steps: 8         # physics steps per control cycle in lockstep (1 kHz / 125 Hz)
    lockstep_timeout: 5.0     # lockstep: wall s without the cycle's command before running free (controller gone)
    thread_priority: 60       # SCHED_FIFO priority of the physics thread where permitted [0, 99] (0 = normal)
    # -- the driver this bridge presents (see config/profiles/; defaults: this package's contract)
    driver_profile: default   # name of the driver profile
    joint_states_topic: joint_states
    wrench_topic: ft_sensor/wrench
    command_topic: joint_commands
    command_type: joint_state # joint_state (sensor_msgs/JointState) | float64_multi_array
                              # (std_msgs/Float64MultiArray, 7 positions in driver_joint_names order)
    driver_joint_names: [""]  # the driver's 7 joint names in chain order ([""] = the model's)
    sensor_frame: ft_sensor   # frame_id of the wrench messages
    sensor_frame_is: ""       # the robot model's frame that sensor_frame is ("" = the same name)
    wrench_sign: 1.0          # 1: the wrench the environment exerts on the tool; -1: the opposite
    state_divider: 1          # joint_states and the wrench every N physics steps (10: 100 Hz, lbr_fri_ros2_stack)
    wrench_mode: sensor       # sensor: the F/T sensor's reading | estimated: as from joint torques (below)
    estimate_cutoff_hz: 10.0  # estimated: first-order low-pass of the external torques, Hz
    estimate_threshold: [2.0, 2.0, 2.0, 0.5, 0.5, 0.5]  # estimated: dead zone per axis, N and N m
    estimate_drift: 0.05      # estimated: random-walk bias, N / sqrt(s) (torques a tenth, N m)
    estimate_noise: 0.3       # estimated: white noise per reading, N (torques a tenth, N m)
