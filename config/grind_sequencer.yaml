# grind_sequencer: ~/grind, ~/cover and ~/cancel: plans with the trajectory_generator, moves in
# the air, runs each pass with the dmp_stepper, lifts. Units: SI (m, s).
/**:
  ros__parameters:
    generator: /trajectory_generator
    stepper: /dmp_stepper
    controller: /impedance_controller
    tool_frame: tool_disc_tcp  # frame of the transit's zero-force set-points
    lift: 0.03                 # m, lift after a pass and before a transit [0.005, 0.2]
    lockstep: false            # true: pace the transit by the controller's cycles
    service_timeout: 30.0      # s, each call to another node [1, 600]
    pass_timeout: 600.0        # s, the longest a pass may run [1, 7200]
