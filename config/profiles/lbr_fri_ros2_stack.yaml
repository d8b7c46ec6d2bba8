# Driver profile: a KUKA LBR iiwa 14 under lbr_fri_ros2_stack (lbr-stack), ros2_control with the
# forward position controller, external wrench estimated from the joint torques (no F/T sensor).
# Give it to the impedance controller (talks to the driver) and, to run the same path here, to
# sim_bridge (presents the driver), after each node's own file:
#   --params-file config/impedance_controller.yaml --params-file config/profiles/lbr_fri_ros2_stack.yaml
# Facts from lbr_fri_ros2_stack's lbr_ros2_control/config/lbr_controllers.yaml and
# lbr_description/ros2_control/lbr_system_config.yaml (check them against the release you run):
# controller_manager update_rate 100 Hz; force_torque_broadcaster frame_id lbr_link_ee (the flange);
# estimated_ft_sensor: 10 Hz external-torque low-pass, thresholds 2 N / 0.5 N m.
# docs/real_arm.md says what to run on the robot side and what to check before the first contact.
/**:
  ros__parameters:
    driver_profile: lbr_fri_ros2_stack
    joint_states_topic: /lbr/joint_states
    wrench_topic: /lbr/force_torque_broadcaster/wrench
    command_topic: /lbr/forward_position_controller/commands
    command_type: float64_multi_array          # std_msgs/Float64MultiArray, 7 positions in this order:
    driver_joint_names: [lbr_A1, lbr_A2, lbr_A3, lbr_A4, lbr_A5, lbr_A6, lbr_A7]
    sensor_frame: lbr_link_ee                  # the wrench's frame_id
    sensor_frame_is: iiwa_flange               # ... which is this package's flange frame (URDF)
    wrench_sign: 1.0                           # external wrench on the robot = the environment's on the tool;
                                               # verify on the arm (docs/real_arm.md, first contact)

# The controller: the driver's period and the estimate.
/**/impedance_controller:
  ros__parameters:
    rate: 100.0                                # = update_rate of the controller_manager
    force_estimate: true                       # bias captured before contact, dead zone undone
    estimate_threshold: [2.0, 2.0, 2.0, 0.5, 0.5, 0.5]   # = estimated_ft_sensor force_*_th, torque_*_th
    estimate_lag: 0.0                          # s of lead against the 10 Hz filter (0 = off)
    contact_force: 3.0                         # N: wider than the dead zone and the estimate's noise
    release_force: 1.0                         # N

# The simulation presenting the driver: its rate, an estimated wrench.
/**/sim_bridge:
  ros__parameters:
    state_divider: 10                          # 1 kHz physics -> 100 Hz joint_states and wrench
    lockstep_steps: 10                         # one control cycle per 10 ms (lockstep)
    command_ramp: 0.0                          # s: commands applied whole (the driver's own command filter
                                               # is not modelled; measured in lockstep, test_real_arm_profile:
                                               # force error RMS 0.41 and 0.46 N applied whole, 0.51 N ramped
                                               # over 10 ms, one run each)
    wrench_mode: estimated
