"""The robot as a URDF and as a pinocchio floating-base model, both from one :class:`Robot`.

The URDF is written from the parameters; the pinocchio model is parsed from that same URDF, so
the closed-form kinematics, the URDF and the dynamics share one source of truth.

Names (ARCHITECTURE.md): base link ``base`` with its origin at P0 and the axes of L0; revolute
joints ``leg{i}_coxa`` (about z), ``leg{i}_femur`` and ``leg{i}_tibia`` (about y); a fixed link
``leg{i}_foot`` at the tip P_i3. Link frames sit at their joints with the axes of the link frames
of :mod:`hexlab.kinematics`; inertias are about each COM in those axes.

Pinocchio state convention (free flyer, spec dynamics §4.3): ``q = [r_P0 (G0), quat(x, y, z, w)
of A^{G0,L0}, 18 joint angles]``, ``v = [Aᵀ·ṙ_P0, Aᵀ·ω, q̇]`` (base twist in the body frame).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from hexlab.meshes import MESH_DIR, mesh_files
from hexlab.robot import JOINT_NAMES, SIDE_SIGN, Robot, inertia_tensor, mirrored_inertia

FloatArray = NDArray[np.float64]


def joint_name(leg: int, joint: int) -> str:
    """URDF name of joint ``joint`` (0 coxa, 1 femur, 2 tibia) of leg ``leg`` (1..6)."""
    return f"leg{leg}_{JOINT_NAMES[joint]}"


def urdf_string(robot: Robot, mesh_dir: str | os.PathLike[str] | None = MESH_DIR) -> str:
    """The URDF of ``robot``; visuals reference STL files in ``mesh_dir`` (None: primitives only).

    ``mesh_dir`` is written as given (absolute, or relative to where the URDF will live).
    """
    files = mesh_files(robot)
    root = ET.Element("robot", name=f"hexlab_{robot.name}")
    base = _link(root, "base")
    _inertial(base, robot.trunk.mass, robot.trunk.com, inertia_tensor(robot.trunk.inertia))
    _visual(base, mesh_dir, files["trunk"], robot.trunk.size, robot.trunk.center)
    if robot.payload is not None:
        load = _link(root, "payload")
        _inertial(load, robot.payload.mass, robot.payload.com, inertia_tensor(robot.payload.inertia))
        _visual(load, mesh_dir, files["payload"], robot.payload.size, robot.payload.center)
        _joint(root, "payload_mount", "fixed", "base", "payload", (0.0, 0.0, 0.0))
    for i in range(6):
        sigma = float(SIDE_SIGN[i])
        side = "left" if sigma < 0 else "right"
        parent, origin = "base", robot.hips[i]
        for j, link in enumerate(robot.links):
            name = joint_name(i + 1, j)
            child = f"{name}_link"
            axis = (0.0, 0.0, 1.0) if j == 0 else (0.0, 1.0, 0.0)
            _joint(root, name, "revolute", parent, child, origin, axis, robot.torque_limit)
            body = _link(root, child)
            vector = robot.link_vectors[i, j]
            com = vector + robot.link_coms[i, j]
            _inertial(body, link.mass, com, inertia_tensor(mirrored_inertia(link.inertia, sigma)))
            part = JOINT_NAMES[j]
            _visual(body, mesh_dir, files[f"{part}_{side}"], (abs(vector[0]), 0.02, 0.02), vector / 2.0)
            parent, origin = child, tuple(vector)
        foot = _link(root, f"leg{i + 1}_foot")
        _visual(foot, mesh_dir, files[f"footpad_{side}"], (0.008, 0.025, 0.025), (0.0, 0.0, 0.0))
        _joint(root, f"leg{i + 1}_foot_mount", "fixed", parent, f"leg{i + 1}_foot", origin)
    ET.indent(root)
    return ET.tostring(root, encoding="unicode", xml_declaration=True)


def write_urdf(robot: Robot, path: str | os.PathLike[str], mesh_dir: str | os.PathLike[str] = MESH_DIR) -> Path:
    """Write the URDF to ``path``, its meshes referenced in ``mesh_dir`` relative to the file's folder."""
    path = Path(path).resolve()
    path.write_text(urdf_string(robot, os.path.relpath(Path(mesh_dir).resolve(), path.parent)))
    return path


@dataclass(frozen=True)
class RobotModel:
    """A pinocchio model of a robot with the index maps the pipeline needs.

    ``q_index[i, j]`` / ``v_index[i, j]`` give the configuration / velocity index of joint j of
    leg i + 1; ``foot_frames[i]`` the frame id of ``leg{i+1}_foot``.
    """

    robot: Robot
    model: pin.Model
    q_index: NDArray[np.int64]
    v_index: NDArray[np.int64]
    foot_frames: tuple[int, ...]
    data: pin.Data = field(repr=False)

    @property
    def mass(self) -> float:
        """Total mass from the pinocchio inertias, kg."""
        return float(sum(inertia.mass for inertia in self.model.inertias))

    def configuration(self, base_position: FloatArray, base_rotation: FloatArray, q: FloatArray) -> FloatArray:
        """Pinocchio ``q`` from P0 (G0, m), A^{G0,L0} and joint angles (6, 3) in rad."""
        config = np.zeros(self.model.nq)
        config[:3] = base_position
        config[3:7] = pin.Quaternion(np.asarray(base_rotation)).coeffs()
        config[self.q_index.reshape(-1)] = np.asarray(q).reshape(-1)
        return config

    def velocity(self, base_rotation: FloatArray, base_velocity: FloatArray, omega: FloatArray,
                 qd: FloatArray) -> FloatArray:
        """Pinocchio ``v`` from ṙ_P0 and ω in G0 (m/s, rad/s) and joint rates (6, 3)."""
        v = np.zeros(self.model.nv)
        rot_t = np.asarray(base_rotation).T
        v[:3], v[3:6] = rot_t @ base_velocity, rot_t @ omega
        v[self.v_index.reshape(-1)] = np.asarray(qd).reshape(-1)
        return v

    def acceleration(self, base_rotation: FloatArray, base_velocity: FloatArray, omega: FloatArray,
                     base_accel: FloatArray, omega_dot: FloatArray, qdd: FloatArray) -> FloatArray:
        """Pinocchio ``a`` (derivative of the body-frame base twist) and q̈ (6, 3)."""
        a = np.zeros(self.model.nv)
        rot_t = np.asarray(base_rotation).T
        w_b = rot_t @ omega
        a[:3] = rot_t @ base_accel - np.cross(w_b, rot_t @ base_velocity)
        a[3:6] = rot_t @ omega_dot
        a[self.v_index.reshape(-1)] = np.asarray(qdd).reshape(-1)
        return a


def build_model(robot: Robot) -> RobotModel:
    """Parse the URDF of ``robot`` into a floating-base pinocchio model (gravity −9.81 ẑ)."""
    model = pin.buildModelFromXML(urdf_string(robot, mesh_dir=None), pin.JointModelFreeFlyer())
    model.gravity = pin.Motion(np.array([0.0, 0.0, -9.81]), np.zeros(3))
    q_index = np.zeros((6, 3), dtype=np.int64)
    v_index = np.zeros((6, 3), dtype=np.int64)
    for i in range(6):
        for j in range(3):
            jid = model.getJointId(joint_name(i + 1, j))
            q_index[i, j] = model.joints[jid].idx_q
            v_index[i, j] = model.joints[jid].idx_v
    feet = tuple(model.getFrameId(f"leg{i + 1}_foot") for i in range(6))
    return RobotModel(robot=robot, model=model, q_index=q_index, v_index=v_index,
                      foot_frames=feet, data=model.createData())


# ---- URDF helpers ------------------------------------------------------------------------------
def _fmt(values: FloatArray | tuple[float, ...]) -> str:
    return " ".join(f"{float(v) + 0.0:.9g}" for v in values)


def _link(root: ET.Element, name: str) -> ET.Element:
    return ET.SubElement(root, "link", name=name)


def _inertial(link: ET.Element, mass: float, com: FloatArray | tuple[float, ...], tensor: FloatArray) -> None:
    inertial = ET.SubElement(link, "inertial")
    ET.SubElement(inertial, "origin", xyz=_fmt(com), rpy="0 0 0")
    ET.SubElement(inertial, "mass", value=f"{mass:.9g}")
    names = {"ixx": (0, 0), "ixy": (0, 1), "ixz": (0, 2), "iyy": (1, 1), "iyz": (1, 2), "izz": (2, 2)}
    ET.SubElement(inertial, "inertia", {k: f"{tensor[ij] + 0.0:.9g}" for k, ij in names.items()})


def _visual(link: ET.Element, mesh_dir: str | os.PathLike[str] | None, filename: str,
            box: tuple[float, ...], center: FloatArray | tuple[float, ...]) -> None:
    visual = ET.SubElement(link, "visual")
    if mesh_dir is None:
        ET.SubElement(visual, "origin", xyz=_fmt(center), rpy="0 0 0")
        ET.SubElement(ET.SubElement(visual, "geometry"), "box", size=_fmt(box))
    else:
        ET.SubElement(visual, "origin", xyz="0 0 0", rpy="0 0 0")
        ET.SubElement(ET.SubElement(visual, "geometry"), "mesh", filename=str(Path(mesh_dir) / filename))


def _joint(root: ET.Element, name: str, kind: str, parent: str, child: str,
           origin: tuple[float, ...], axis: tuple[float, ...] | None = None, effort: float = 0.0) -> None:
    joint = ET.SubElement(root, "joint", name=name, type=kind)
    ET.SubElement(joint, "parent", link=parent)
    ET.SubElement(joint, "child", link=child)
    ET.SubElement(joint, "origin", xyz=_fmt(origin), rpy="0 0 0")
    if axis is not None:
        ET.SubElement(joint, "axis", xyz=_fmt(axis))
        ET.SubElement(joint, "limit", lower=f"{-np.pi:.9g}", upper=f"{np.pi:.9g}", effort=f"{effort:.9g}",
                      velocity="20")
