"""Print, as JSON, the parameters each node declares and the defaults its code gives them.

Run by test_node_config.py in a process of its own (``python test/node_defaults.py BAG CONFIG_DIR
NODE...``): each node is constructed on a fresh default context (ROS_DOMAIN_ID and discovery
from the caller's environment, no signal handlers of rclpy's), then destroyed; then again with
``--params-file CONFIG_DIR/<node>.yaml`` when that exists. Nothing is spun, so no node does any
work; the ones that start threads stop them in ``destroy_node``. The defaults are what the code
passes to ``declare_parameter`` (recorded by wrapping it), so the overrides a node needs to be
constructed do not change them: bag_player is given BAG and ``start_paused`` (it refuses to
start without a bag and would otherwise play it).

Output, one JSON line: ``{node: {"declared": {name: {"default": value} | {"unset": type name}},
"values": {name: value after construction} or the construction's error, "values_with_file":
the same with the config file}}`` (rclpy's own parameters left out).
"""
from __future__ import annotations

import importlib
import json
import os
import sys

import rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions

#: node -> (module in geo_dmp_ros.nodes, class)
NODE_CLASSES = {
    "sim_bridge": ("sim_bridge", "SimBridge"),
    "impedance_controller": ("impedance_controller", "ImpedanceController"),
    "dmp_stepper": ("dmp_stepper", "DmpStepper"),
    "trajectory_generator": ("trajectory_generator", "TrajectoryGenerator"),
    "surface_encoder": ("surface_encoder", "SurfaceEncoder"),
    "demo_recorder": ("demo_recorder", "DemoRecorder"),
    "bag_player": ("bag_player", "BagPlayer"),
    "demonstrator": ("demonstrator", "Demonstrator"),
    "grind_sequencer": ("grind_sequencer", "GrindSequencer"),
}


def _plain(value: object) -> object:
    """A parameter value as JSON has it (rclpy gives arrays as array.array or lists)."""
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    return [_plain(v) for v in value]  # type: ignore[attr-defined]


def _construct(name: str, ros_args: list[str]) -> tuple[dict[str, object] | str, set[str]]:
    """Construct node ``name`` on a fresh default context with ``ros_args``, destroy it: (the
    node's parameter values, rclpy's own left out, or the construction's error; the names of
    rclpy's own parameters)."""
    rclpy.init(args=["--ros-args", *ros_args], signal_handler_options=SignalHandlerOptions.NO)
    try:
        plain = Node("plain_node")
        own = set(plain._parameters)  # rclpy's own (use_sim_time, ...)
        plain.destroy_node()
        module, cls = NODE_CLASSES[name]
        factory = getattr(importlib.import_module(f"geo_dmp_ros.nodes.{module}"), cls)
        try:
            node = factory()
        except Exception as exc:  # noqa: BLE001 - reported to the test
            return f"{type(exc).__name__}: {exc}", own
        values = {n: _plain(p.value) for n, p in node._parameters.items() if n not in own}
        node.destroy_node()
        return values, own
    finally:
        rclpy.try_shutdown()


def main(bag: str, config: str, nodes: list[str]) -> int:
    target = [""]
    declared: dict[str, dict] = {}
    original = Node.declare_parameter

    def recording(self: Node, name: str, value: object = None, *args: object, **kwargs: object) -> Parameter:
        if target[0] and self.get_name() == target[0]:
            if value is None or isinstance(value, Parameter.Type):
                declared[name] = {"unset": value.name if value is not None else "NOT_SET"}
            else:
                declared[name] = {"default": _plain(value)}
        return original(self, name, value, *args, **kwargs)

    Node.declare_parameter = recording  # type: ignore[method-assign]
    needed = ["-p", f"bag:={bag}", "-p", "start_paused:=true"]
    out = {}
    for name in nodes:
        target[0] = name
        declared.clear()
        values, own = _construct(name, needed)
        target[0] = ""
        out[name] = {"declared": {n: d for n, d in declared.items() if n not in own}, "values": values}
        path = os.path.join(config, f"{name}.yaml")
        if os.path.isfile(path):
            out[name]["values_with_file"] = _construct(name, ["--params-file", path, *needed])[0]
    print(json.dumps(out), flush=True)
    return 0


if __name__ == "__main__":
    code = main(sys.argv[1], sys.argv[2], sys.argv[3:])
    sys.stdout.flush()
    os._exit(code)  # a node's daemon thread still winding down does not hold the process
