rosbag2_bagfile_information:
  version: 9
  storage_identifier: mcap
  duration:
    nanoseconds: 10675210654
  starting_time:
    nanoseconds_since_epoch: 1797159105545874567
  message_count: 11521
  topics_with_message_count:
  - topic_metadata:
      name: /tool_pose
      type: geometry_msgs/msg/PoseStamped
      serialization_format: cdr
      offered_qos_profiles:
      - history: unknown
        depth: 0
        reliability: best_effort
        durability: volatile
        deadline:
          sec: 9223372036
          nsec: 854775807
        lifespan:
          sec: 9223372036
          nsec: 854775807
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8
    message_count: 1331
  - topic_metadata:
      name: /ft_sensor/wrench
      type: geometry_msgs/msg/WrenchStamped
      serialization_format: cdr
      offered_qos_profiles:
      - history: unknown
        depth: 0
        reliability: best_effort
        durability: volatile
        deadline:
          sec: 9223372036
          nsec: 854775807
        lifespan:
          sec: 9223372036
          nsec: 854775807
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_8dc3deaf06b2ab281f9f9a742a8961c328ca7cec16e3fd6586d3a5c83fa78f77
    message_count: 10190
  compression_format: ''
  compression_mode: ''
  relative_file_paths:
  - demo_20261213-105145_0.mcap
  files:
  - path: demo_20261213-105145_0.mcap
    starting_time:
      nanoseconds_since_epoch: 1797159105545874567
    duration:
      nanoseconds: 10675210654
    message_count: 11521
  custom_data:
    recorded_by: /demo_recorder
  ros_distro: jazzy
