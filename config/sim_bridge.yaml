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
    world_frame: world
    command_timeout: 0.5      # s without joint_commands -> hold the measured joints (0: keep the last set-point)
    legacy_io: false          # true: message objects, one executor callback per command (for comparison)
    lockstep: false           # true: every lockstep_steps steps wait for the controller's command (sim time)
    lockstep_steps: 8         # physics steps per control cycle in lockstep (1 kHz / 125 Hz)
    lockstep_timeout: 5.0     # lockstep: wall s without the cycle's command before running free (controller gone)
