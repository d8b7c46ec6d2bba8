# demonstrator: the stand-in for the craftsman (simulation only): ~/demonstrate drags the arm
# through one human-like pass. Units: SI (m, s, Hz). A change of a pass parameter restarts the
# walk through the raster lines at pass_index.
/**:
  ros__parameters:
    part: gentle               # gentle | curved | ridge | coated | chamfer, as the sim_bridge's
    pattern: auto              # raster | chamfer | auto (raster on free-form parts)
    pass_index: 0              # the raster line to start with
    n_passes: 5                # raster lines
    step_over: 0.0             # m between lines (0 = spread over the part)
    direction: x               # x | y
    margin: 0.02               # m
    seed: 0                    # the craftsman's variation
    speed: 1.0                 # factor on every speed of the pass [0.1, 10] (human feed 15-30 mm/s at 1)
    rate: 125.0                # Hz of the set-points [10, 1000]
    world_frame: world
    tool_frame: tool_disc_tcp
    contact_timeout: 4.0       # s, longest wait for the force after touching
    feedback_timeout: 0.5      # s: feedback older than this counts as missing
    first_feedback_timeout: 10.0  # s: the wait for feedback while none has come since start-up
    enable_service: impedance_controller/enable  # called with true before each pass ("" = never)
    lockstep: false            # true: paced by the controller's tool_pose (simulated time)
    thread_priority: 50        # SCHED_FIFO priority of the process while a pass plays [0, 99] (0 = normal)
