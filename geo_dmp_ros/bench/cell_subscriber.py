"""The external subscriber of ``geo-dmp bench cell``: a process of its own
(``python -m geo_dmp_ros.bench.cell_subscriber --out FILE``, domain from ``ROS_DOMAIN_ID``).

It must not disturb what it measures, so no executor runs in it: it subscribes raw
(serialized, never deserialized) to the 1 kHz streams ``joint_states``, ``ft_sensor/wrench``,
``grind/desired_pose`` and to ``joint_commands``, ``clock`` and ``sim/real_time_factor``
(best effort, deep histories), and every :data:`POLL_PERIOD` takes whatever waits, keeping the
middleware's receive time of each message (``received_timestamp``, wall clock, set by the DDS
thread on arrival, so a late take does not move it) and, for ``grind/desired_pose``, the
publisher's source timestamp (which tells the bench's hover set-points from the stepper's). The
simulated time of ``clock`` is read straight from its CDR bytes. On SIGTERM or SIGINT it writes
everything to ``FILE`` (``.npz``) and exits 0; :func:`load_subscriber_record` reads it back.
"""
from __future__ import annotations

import argparse
import os
import signal
import sys
import time
from array import array
from pathlib import Path
from typing import Sequence

import numpy as np
import rclpy
from geometry_msgs.msg import PoseStamped, WrenchStamped
from rclpy.signals import SignalHandlerOptions
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from ..nodes import cdr
from ..nodes.qos import best_effort

#: What the external subscriber takes: topic -> message type (all taken raw).
SUBSCRIBED = {
    "joint_states": JointState,
    "ft_sensor/wrench": WrenchStamped,
    "grind/desired_pose": PoseStamped,
    "joint_commands": JointState,
    "clock": Clock,
    "sim/real_time_factor": Float64,
}
#: Seconds between two takes (the histories below hold 1 s of a 1 kHz stream).
POLL_PERIOD = 0.005
SUBSCRIBER_NODE = "cell_subscriber"
_QOS = best_effort(1000)


def _npz_key(topic: str) -> str:
    return topic.replace("/", "__")


def run_subscriber(out: Path, poll: float = POLL_PERIOD) -> int:
    """The external subscriber's main loop (see the module doc); returns the exit code."""
    stopping = [False]

    def on_signal(_signo: int, _frame: object) -> None:
        stopping[0] = True

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node(SUBSCRIBER_NODE, enable_rosout=False, start_parameter_services=False)
    subs = {t: node.create_subscription(cls, t, lambda _m: None, _QOS, raw=True) for t, cls in SUBSCRIBED.items()}
    recv = {t: array("q") for t in subs}
    source = array("q")  # grind/desired_pose only
    sim_ns = array("q")  # clock only
    rtf = array("d")  # sim/real_time_factor only
    clock = time.time_ns
    print(f"{SUBSCRIBER_NODE}: subscribed to {', '.join(subs)} (domain {node.context.get_domain_id()})", flush=True)

    def take_all() -> int:
        n = 0
        for topic, sub in subs.items():
            times = recv[topic]
            handle, msg_type = sub.handle, sub.msg_type
            while True:
                with handle:
                    taken = handle.take_message(msg_type, True)
                if taken is None:
                    break
                data, info = taken
                times.append(info.get("received_timestamp") or clock())
                n += 1
                if topic == "grind/desired_pose":
                    source.append(info.get("source_timestamp") or times[-1])
                elif topic == "clock":
                    sec, nsec = cdr.read_clock(data)
                    sim_ns.append(sec * 1_000_000_000 + nsec)
                elif topic == "sim/real_time_factor":
                    rtf.append(cdr.read_float64(data))
        return n

    try:
        while not stopping[0]:
            time.sleep(poll)
            take_all()
        take_all()
    finally:
        arrays = {_npz_key(t): np.frombuffer(a, dtype=np.int64) for t, a in recv.items()}
        arrays["desired_pose_source_ns"] = np.frombuffer(source, dtype=np.int64)
        arrays["clock_sim_ns"] = np.frombuffer(sim_ns, dtype=np.int64)
        arrays["rtf_reports"] = np.frombuffer(rtf, dtype=np.float64)
        tmp = out.with_name(out.name + ".part.npz")
        np.savez(tmp, **arrays)
        os.replace(tmp, out)
        node.destroy_node()
        rclpy.try_shutdown()
    print(f"{SUBSCRIBER_NODE}: wrote {out}: " + ", ".join(f"{t} {len(a)}" for t, a in recv.items()), flush=True)
    return 0


def load_subscriber_record(path: Path) -> dict[str, np.ndarray]:
    """What :func:`run_subscriber` wrote: receive times (ns, wall clock) per topic, plus
    ``desired_pose_source_ns``, ``clock_sim_ns`` and ``rtf_reports``."""
    with np.load(path) as z:
        out = {k: z[k] for k in z.files}
    for topic in SUBSCRIBED:
        out[topic] = out.pop(_npz_key(topic), np.zeros(0, np.int64))
    return out


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m geo_dmp_ros.bench.cell_subscriber",
                                 description="the external subscriber of geo-dmp bench cell")
    ap.add_argument("--out", required=True, help=".npz file written on SIGTERM / SIGINT")
    args = ap.parse_args(argv)
    return run_subscriber(Path(args.out))


if __name__ == "__main__":
    sys.exit(main())
