"""The MuJoCo grinding cell, assembled with MjSpec from the package URDF.

The arm comes from the same URDF pinocchio reads (:func:`geo_dmp_ros.robot.model.load_urdf`,
fixed links kept), so the F/T sensor and TCP bodies exist in both. This module adds what the
URDF cannot say: motor armature, the F/T sensor's force/torque sensors, collision filtering,
the workpiece on a table, the floor, lights and a camera, and the contact parameters.

Contact model (docs/robot_cell.md): tool tip and part share ``solref = (timeconst,
dampratio) = (0.01, 1)`` and ``solimp = (0.95, 0.99, 0.5 mm)``. Measured, pressing 10-40 N
(``geo-dmp``-independent script in the docs): the contact is a hard, linear spring,
1.3-5.3 um of penetration on the hfield parts (7.6 MN/m) and 10-41 um on the faceted chamfer
(1 MN/m), critically damped. The compliance the force controller works against is the arm's
joint impedance (about 3-4 kN/m at the TCP with K = 1500 N m/rad), as with the real arm in
joint impedance mode. Friction defaults to 0 (see ContactParams). Only the tool tip collides,
and only with the workpiece: arm links are visual.
"""
from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from ..core.parts import ChamferPart, FreeFormPart, get_part
from ..robot import model as desc
from . import workpieces


#: Reflected motor inertia per joint, kg m^2. Not published by KUKA; estimates of the order a
#: 1:160 harmonic drive gives. They also keep the 1 kHz integration of K = 1500 N m/rad stiff
#: wrist joints well inside the stable range.
ARMATURE = np.array([0.4, 0.4, 0.25, 0.25, 0.1, 0.08, 0.08])

TOOL_GEOM_GROUP = 0
PART_GEOM_GROUP = 2
#: Collision bits: the tool tip (contype 1) meets only the workpiece (conaffinity 1).
_TOOL_CONTYPE, _PART_CONAFFINITY = 1, 1


@dataclass(frozen=True)
class ContactParams:
    """Contact parameters of the tool-part pair.

    Attributes
    ----------
    timeconst : float
        MuJoCo solref time constant, s (>= 2 physics steps).
    dampratio : float
        MuJoCo solref damping ratio.
    solimp : tuple of float
        MuJoCo solimp (dmin, dmax, width, midpoint, power).
    friction : float
        Sliding (Coulomb) friction coefficient. Default 0: with any Coulomb friction
        (measured from 0.02 up) the rigid sphere tip sliding under the compliant arm chatters
        at ~150 Hz (friction-induced vibration, contact lost for single steps), on an hfield
        and on a plane alike; a spinning abrasive's cutting forces are not modelled either.
    """

    timeconst: float = 0.01
    dampratio: float = 1.0
    solimp: tuple[float, float, float, float, float] = (0.95, 0.99, 0.0005, 0.5, 2.0)
    friction: float = 0.0


def build_spec(part: str, tool: str, contact: ContactParams = ContactParams(), timestep: float = 0.001) -> mujoco.MjSpec:
    """The cell as an editable MjSpec: arm with ``tool``, F/T sensor, ``part`` on a table.

    Parameters
    ----------
    part : {'gentle', 'curved', 'ridge', 'chamfer'}
    tool : {'disc', 'pen'}
    contact : ContactParams
    timestep : float
        Physics step, s (1 kHz by default, as the real arm's servo loop).
    """
    if not 0.0 < timestep <= 0.005:
        raise ValueError(f"timestep must be in (0, 0.005] s, got {timestep}")
    if contact.timeconst < 2 * timestep:
        raise ValueError(f"contact timeconst {contact.timeconst} s is below two physics steps ({2 * timestep} s)")
    model_part = get_part(part)
    spec = mujoco.MjSpec.from_string(desc.load_urdf(tool))
    spec.modelname = f"iiwa14_{tool}_{part}"
    spec.option.timestep = timestep
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.visual.global_.offwidth = 1280
    spec.visual.global_.offheight = 960

    for name, arm in zip(desc.JOINT_NAMES, ARMATURE):
        spec.joint(name).armature = float(arm)

    tool_link = desc.TOOLS[tool][0]
    _filter_collisions(spec, tool_link, contact)

    sensor_body = spec.body(desc.FT_FRAME)
    sensor_body.add_site(name="ft_site", pos=[0, 0, 0], size=[0.005, 0, 0], group=4)
    spec.add_sensor(name="ft_force", type=mujoco.mjtSensor.mjSENS_FORCE,
                    objtype=mujoco.mjtObj.mjOBJ_SITE, objname="ft_site")
    spec.add_sensor(name="ft_torque", type=mujoco.mjtSensor.mjSENS_TORQUE,
                    objtype=mujoco.mjtObj.mjOBJ_SITE, objname="ft_site")
    tcp = spec.body(desc.tcp_frame(tool))
    tcp.add_site(name="tcp_site", pos=[0, 0, 0], size=[0.003, 0, 0], group=4)

    _add_environment(spec)
    if isinstance(model_part, FreeFormPart):
        _add_freeform(spec, model_part, contact)
    else:
        _add_chamfer(spec, model_part, contact)
    return spec


def build_model(part: str, tool: str, contact: ContactParams = ContactParams(), timestep: float = 0.001) -> mujoco.MjModel:
    """Compiled :func:`build_spec`."""
    return build_spec(part, tool, contact, timestep).compile()


def _filter_collisions(spec: mujoco.MjSpec, tool_link: str, contact: ContactParams) -> None:
    solref = [contact.timeconst, contact.dampratio]
    for geom in spec.geoms:
        is_tip = geom.parent.name == tool_link and int(geom.group) == 0
        if is_tip:
            geom.contype, geom.conaffinity = _TOOL_CONTYPE, 0
            geom.friction = [contact.friction, 0.005, 0.0001]
            geom.solref, geom.solimp = solref, list(contact.solimp)
            geom.condim = 3
            geom.rgba = [0.55, 0.25, 0.15, 1.0]
            geom.name = "tool_tip"
        else:
            geom.contype, geom.conaffinity = 0, 0


def _part_geom_common(geom: mujoco.MjsGeom, contact: ContactParams) -> None:
    geom.contype, geom.conaffinity = 0, _PART_CONAFFINITY
    geom.friction = [contact.friction, 0.005, 0.0001]
    geom.solref, geom.solimp = [contact.timeconst, contact.dampratio], list(contact.solimp)
    geom.condim = 3
    geom.group = PART_GEOM_GROUP


def _add_environment(spec: mujoco.MjSpec) -> None:
    tex = spec.add_texture(name="grid", type=mujoco.mjtTexture.mjTEXTURE_2D,
                           builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER, width=256, height=256,
                           rgb1=[0.32, 0.34, 0.36], rgb2=[0.26, 0.28, 0.30])
    spec.add_material(name="floor", textures=["", tex.name] + [""] * 8, texrepeat=[8, 8])
    world = spec.worldbody
    world.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[2, 2, 0.05],
                   material="floor", contype=0, conaffinity=0)
    # A low key light from the side shades the free-form surfaces so their shape shows.
    world.add_light(name="key", pos=[1.2, -1.2, 1.2], dir=[-0.6, 1.2, -1.0], diffuse=[0.75, 0.75, 0.75])
    world.add_light(name="top", pos=[0.6, 0.0, 2.5], dir=[0.0, 0.0, -1.0], diffuse=[0.3, 0.3, 0.3],
                    castshadow=False)
    world.add_light(name="fill", pos=[-1.0, 1.0, 2.0], dir=[0.5, -0.5, -1.0], diffuse=[0.4, 0.4, 0.4])
    world.add_camera(name="cell", pos=[1.55, -1.05, 0.95], xyaxes=[0.56, 0.83, 0, -0.30, 0.20, 0.93])
    world.add_camera(name="closeup", pos=[0.95, -0.35, 0.42], xyaxes=[0.56, 0.83, 0, -0.35, 0.24, 0.91])


def _add_table(spec: mujoco.MjSpec, top: float) -> None:
    spec.worldbody.add_geom(name="table", type=mujoco.mjtGeom.mjGEOM_BOX, pos=[0.6, 0.0, top / 2],
                            size=[0.25, 0.25, top / 2], rgba=[0.45, 0.33, 0.22, 1.0],
                            contype=0, conaffinity=0)


def _add_freeform(spec: mujoco.MjSpec, part: FreeFormPart, contact: ContactParams) -> None:
    hf = workpieces.heightfield(part)
    nrow, ncol = hf.elevation.shape
    spec.add_hfield(name="part_surface", nrow=nrow, ncol=ncol, size=list(hf.size),
                    userdata=hf.elevation.astype(np.float32).ravel().tolist())
    base_bottom = hf.pos[2] - hf.size[3]
    _add_table(spec, base_bottom)
    geom = spec.worldbody.add_geom(name="part", type=mujoco.mjtGeom.mjGEOM_HFIELD, hfieldname="part_surface",
                                   pos=hf.pos.tolist(), rgba=[0.55, 0.60, 0.68, 1.0])
    if part.coating is not None:
        _add_coating_texture(spec, geom, part, hf)
    _part_geom_common(geom, contact)


#: Colours of the coating in pictures: black paint (thicker is darker), grey putty beneath.
PAINT_RGB = np.array([0.06, 0.06, 0.07])
PUTTY_RGB = np.array([0.62, 0.62, 0.60])


def _add_coating_texture(spec: mujoco.MjSpec, geom: mujoco.MjsGeom, part: FreeFormPart,
                         hf: workpieces.HeightFieldData) -> None:
    """Paint the hfield with the coating: putty grey where the paint is thin, black where thick
    (MuJoCo stretches a 2D texture once over the whole hfield)."""
    assert part.coating is not None
    n = 256
    rx, ry = hf.size[0], hf.size[1]
    # MuJoCo lays a 2D texture on an hfield with its columns along +x and its rows along -y,
    # from the +y edge (checked from above: paint on y > 0 must show on the part's +y half).
    lx, ly = np.meshgrid(np.linspace(-rx, rx, n), np.linspace(ry, -ry, n))
    paint_mm = 1000.0 * part.coating.paint_at(lx, ly)
    cover = np.clip(paint_mm / 2.0, 0.0, 1.0)[..., None]  # 2 mm and more: full black
    rgb = (PUTTY_RGB * (1.0 - cover) + PAINT_RGB * cover)
    data = (255 * rgb).astype(np.uint8)
    tex = spec.add_texture(name="coating", type=mujoco.mjtTexture.mjTEXTURE_2D, width=n, height=n, nchannel=3)
    tex.data = data.tobytes()
    spec.add_material(name="coating", textures=["", tex.name] + [""] * 8, texuniform=False, texrepeat=[1, 1])
    geom.material = "coating"
    geom.rgba = [1.0, 1.0, 1.0, 1.0]


def _add_chamfer(spec: mujoco.MjSpec, part: ChamferPart, contact: ContactParams) -> None:
    prisms = workpieces.chamfer_segments(part)
    bottom = float(min(p[:, 2].min() for p in prisms))
    _add_table(spec, bottom)
    body = spec.worldbody.add_body(name="chamfer_part")
    for i, verts in enumerate(prisms):
        spec.add_mesh(name=f"chamfer_seg_{i}", uservert=verts.ravel().tolist())
        geom = body.add_geom(name=f"chamfer_{i}", type=mujoco.mjtGeom.mjGEOM_MESH, meshname=f"chamfer_seg_{i}",
                             rgba=[0.78, 0.80, 0.83, 1.0])
        _part_geom_common(geom, contact)
