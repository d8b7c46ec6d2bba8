# A lockstep cell at low priority (scripts/cell_up.sh --lockstep --low-priority, and every node
# scripts/start_node.sh adds to it): applied after each node's own config. Starved for a while,
# such a cell is slow, not broken: no real-time loops, and its wall-clock watchdogs wait longer
# (the bridge before it runs free, the controller for a set-point while the stream asks for no
# force, the demonstrator for feedback, the stepper for a tool_pose: a busy loop beside one
# starved its demonstrator's 0.5 s feedback wait). Units: s.
/**:
  ros__parameters:
    thread_priority: 0
sim_bridge:
  ros__parameters:
    lockstep_timeout: 30.0
impedance_controller:
  ros__parameters:
    lockstep_wait: 2.0
demonstrator:
  ros__parameters:
    feedback_timeout: 5.0
dmp_stepper:
  ros__parameters:
    lockstep_timeout: 30.0
