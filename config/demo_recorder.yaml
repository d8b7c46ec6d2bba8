# demo_recorder: records topics into one MCAP bag per demonstration (~/start, ~/stop). SIGINT and
# SIGTERM close an open bag completely before the node exits.
/**:
  ros__parameters:
    topics: [joint_states, ft_sensor/wrench, tool_pose]  # each name or name:pkg/msg/Type
    output_dir: recordings     # bags go here (relative to the working directory)
    prefix: demo               # bag folder <output_dir>/<prefix>_<YYYYmmdd-HHMMSS>[_k]
    chunk_period: 0.25         # s [0.01, 0.5]: the open chunk is written at least this often
    compression: zstd          # zstd | lz4 | none
    qos_depth: 1000            # subscription history depth [1, 100000]
    reliability: auto          # auto (as the publishers offer) | best_effort | reliable
    autostart: false           # start recording a bag at once
    thread_priority: 40        # SCHED_FIFO priority of the intake [0, 99] (0 = normal scheduling)
