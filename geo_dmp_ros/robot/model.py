"""The iiwa 14 robot description: the URDF shipped with the package and its fixed facts.

One URDF serves pinocchio and MuJoCo. It carries both tools on the force/torque sensor;
:func:`load_urdf` removes the tool that is not mounted, so both libraries always see the same
single-tool arm (same frames, same masses).
"""
from __future__ import annotations

import xml.etree.ElementTree as ET
from importlib import resources

import numpy as np

#: Joint names in chain order (the order of every joint vector in this package).
JOINT_NAMES: tuple[str, ...] = tuple(f"iiwa_joint_{i}" for i in range(1, 8))
#: Position limits, rad (KUKA data sheet: +-170, 120, 170, 120, 170, 120, 175 deg).
Q_MIN = -np.deg2rad([170.0, 120.0, 170.0, 120.0, 170.0, 120.0, 175.0])
Q_MAX = -Q_MIN
#: Velocity limits, rad/s (85, 85, 100, 75, 130, 135, 135 deg/s).
QD_MAX = np.deg2rad([85.0, 85.0, 100.0, 75.0, 130.0, 135.0, 135.0])
#: Torque limits, N m.
TAU_MAX = np.array([320.0, 320.0, 176.0, 176.0, 110.0, 40.0, 40.0])

FLANGE_FRAME = "iiwa_flange"
FT_FRAME = "ft_sensor"
#: Mountable tools: tool name -> (tool link, TCP frame).
TOOLS: dict[str, tuple[str, str]] = {
    "pen": ("tool_pen", "tool_pen_tcp"),
    "disc": ("tool_disc", "tool_disc_tcp"),
}


def tcp_frame(tool: str) -> str:
    """Name of the TCP frame of ``tool`` ('pen' or 'disc')."""
    return _check_tool(tool)[1]


def _check_tool(tool: str) -> tuple[str, str]:
    try:
        return TOOLS[tool]
    except KeyError:
        raise ValueError(f"unknown tool {tool!r}; tools: {', '.join(TOOLS)}") from None


def urdf_text() -> str:
    """The full URDF (both tools) as shipped in ``geo_dmp_ros/robot/urdf/iiwa14.urdf``."""
    return resources.files("geo_dmp_ros.robot").joinpath("urdf/iiwa14.urdf").read_text()


def load_urdf(tool: str | None) -> str:
    """The URDF with only ``tool`` mounted (``None`` keeps both, for inspection).

    Parameters
    ----------
    tool : {'pen', 'disc'} or None

    Returns
    -------
    str
        URDF XML text.
    """
    text = urdf_text()
    if tool is None:
        return text
    _check_tool(tool)
    root = ET.fromstring(text)
    drop_links = {name for other, (link, tcp) in TOOLS.items() if other != tool for name in (link, tcp)}
    for link in [e for e in root.findall("link") if e.get("name") in drop_links]:
        root.remove(link)
    for joint in [e for e in root.findall("joint") if e.find("child").get("link") in drop_links]:  # type: ignore[union-attr]
        root.remove(joint)
    return ET.tostring(root, encoding="unicode")
