"""geo_dmp_ros.bench: what measures or drives the cell from outside, none of it a node.

The bodies of the ``geo-dmp bench ...`` commands (:mod:`.cell`, :mod:`.faults`,
:mod:`.stepper_stream`, :mod:`.recorder`, :mod:`.sim`), the probes and helpers they and the
multi-process tests run (:mod:`.cell_probe`, :mod:`.stream_monitor`, :mod:`.rate_publisher`,
:mod:`.cell_subscriber`, :mod:`.pass_driver`), child processes (:mod:`.processes`), measurements
(:mod:`.measure`) and the benches' output (:mod:`.output`). Importing this package loads no ROS.
"""
