# dmp_stepper: learns a skill from a demonstration and streams its set-points (desired pose and
# normal force) to the impedance controller at rate_hz. Units: SI (m, N, s, Hz). Ranges are in
# each parameter's descriptor; docs/dmp_stepper.md describes the node.
/**:
  ros__parameters:
    method: geo                # geo (synchronized, the Geo-DMP) | quat | riemannian (time-based baselines)
    rate_hz: 1000.0            # set-point rate, Hz [10, 2000]
    speed: 1.0                 # feed factor on the demonstrated speed [0.01, 10]
    frame_id: world            # frame of the poses (read-only)
    tool_frame: tool           # frame of grind/desired_wrench (read-only)
    demo_bag: ""               # learn from this demonstration bag at start ("" = none; at most one of the two)
    demo_csv: ""               # learn from this demonstration CSV at start ("" = none)
    bag_pose_topic: tool_pose  # pose topic in demo_bag
    bag_wrench_topic: ft_sensor/wrench  # wrench topic in demo_bag
    trim_still: true           # learn demo_bag / demo_csv from the tool's first motion to its last
    max_force: 60.0            # N, largest desired normal force published [0, 1000]
    max_jump: 0.01             # m, largest position step between set-points [1e-5, 1]
    negative_force_tolerance: 0.5  # N: desired forces in [-tol, 0) go out as 0 N [0, 10]
    progress_rate_hz: 50.0     # Hz of grind/progress [1, 1000]
    baseline_step_hz: 250.0    # Hz, step rate of the time-based baselines [10, 2000]
    start_from_measured: false # start the DMPs at the measured pose
    baseline_feedback: false   # quat/riemannian: measured pose and velocity as the DMP state (runs away in the cell)
    thread_priority: 50        # SCHED_FIFO priority of the stream thread [0, 99] (0 = normal scheduling)
    controller_status_topic: /impedance_controller/status  # the controller's JSON status: a fault there
                               # ends a running pass and refuses ~/start ("" = do not watch; read-only)
    legacy_io: false           # true: rclpy message objects (for comparison in geo-dmp bench cell; read-only)
    lockstep: false            # true: set-points stamped and paced in simulated time (read-only)
    lockstep_timeout: 5.0      # lockstep: wall s without a new tool_pose -> the pass ends with a fault [0.1, 600]
    stall_timeout: 3.0         # s a geo pass's progress may stand still (0.1 mm) before a fault [0, 600] (0 = never)
    pose_hold_after: 0.012     # s without a new tool_pose after which a geo pass's phase holds [0, 1] (0 = never)
