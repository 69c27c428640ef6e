"""The combined UR5e + 2F-85 URDF: loads everywhere, frames where they belong, sane inertials."""

from __future__ import annotations

import math
import warnings
import xml.etree.ElementTree as ET
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pinocchio as pin
import pybullet as p
import pytest

from robots.assets import (
    ARM_JOINT_NAMES,
    COUPLING_OFFSET,
    FINGER_PAD_LINKS,
    GRIPPER_BASE_LINK,
    GRIPPER_CLOSED,
    GRIPPER_DRIVER_JOINT,
    GRIPPER_MIMIC,
    GRIPPER_OPEN,
    PAD_CENTRE_Z_CLOSED,
    PAD_CENTRE_Z_OPEN,
    TCP_LINK,
    TCP_Z_IN_GRIPPER,
    TOOL0_LINK,
    airo_models_dir,
    combined_urdf_path,
    combined_urdf_string,
    gripper_joint_positions,
    write_combined_urdf,
)
from robots.errors import AssetError
from scenes.transforms import pybullet_pose_to_matrix, rot_z, translation

PAD_SIZE = (0.022, 0.00635, 0.0375)  # [m], box of each finger pad (x, y, z in the pad frame)


@pytest.fixture(scope="module")
def bullet() -> Iterator[tuple[int, int, dict[str, int], dict[str, int]]]:
    """(client, body, joint index by joint name, link index by link name) in a DIRECT client."""
    cid = p.connect(p.DIRECT)
    body = p.loadURDF(str(combined_urdf_path()), useFixedBase=True, physicsClientId=cid)
    joints: dict[str, int] = {}
    links: dict[str, int] = {}
    for j in range(p.getNumJoints(body, physicsClientId=cid)):
        info = p.getJointInfo(body, j, physicsClientId=cid)
        joints[info[1].decode()] = j
        links[info[12].decode()] = j
    yield cid, body, joints, links
    p.disconnect(physicsClientId=cid)


def _set_gripper(bullet: tuple[int, int, dict[str, int], dict[str, int]], finger: float) -> None:
    cid, body, joints, _ = bullet
    for name, value in gripper_joint_positions(finger).items():
        p.resetJointState(body, joints[name], value, physicsClientId=cid)


def _link_T(bullet: tuple[int, int, dict[str, int], dict[str, int]], link: str) -> np.ndarray:
    cid, body, _, links = bullet
    st = p.getLinkState(body, links[link], computeForwardKinematics=True, physicsClientId=cid)
    return pybullet_pose_to_matrix(st[4], st[5])


# --- the file ------------------------------------------------------------------------------


def test_string_is_clean_urdf_with_absolute_existing_meshes() -> None:
    text = combined_urdf_string()
    assert "drake" not in text
    assert "transmission" not in text
    root = ET.fromstring(text)  # strict parser: no undeclared prefixes left
    meshes = [m.get("filename", "") for m in root.iter("mesh")]
    assert len(meshes) >= 20
    pkg = airo_models_dir()
    for fn in meshes:
        path = Path(fn)
        assert path.is_absolute(), fn
        assert path.is_file(), fn
        assert pkg in path.parents, f"{fn} is not inside the installed airo_models"


def test_write_combined_urdf_and_cache(tmp_path: Path) -> None:
    out = write_combined_urdf(tmp_path / "sub" / "robot.urdf")
    assert out == tmp_path / "sub" / "robot.urdf"
    assert out.read_text(encoding="utf-8") == combined_urdf_string()
    cached = combined_urdf_path()
    assert cached.is_file() and cached.read_text(encoding="utf-8") == combined_urdf_string()
    assert combined_urdf_path() == cached


def test_every_link_has_an_inertial_and_no_unit_mass() -> None:
    root = ET.fromstring(combined_urdf_string())
    for link in root.findall("link"):
        inertial = link.find("inertial")
        assert inertial is not None, link.get("name")
        mass = float(inertial.find("mass").get("value"))  # type: ignore[union-attr]
        assert 0.0 < mass < 10.0 and mass != 1.0, (link.get("name"), mass)


def test_mimic_table_matches_urdf() -> None:
    root = ET.fromstring(combined_urdf_string())
    found = {}
    for joint in root.findall("joint"):
        mimic = joint.find("mimic")
        if mimic is not None:
            assert mimic.get("joint") == GRIPPER_DRIVER_JOINT
            assert float(mimic.get("offset", "0")) == 0.0
            found[joint.get("name")] = float(mimic.get("multiplier", "1"))
    assert found == GRIPPER_MIMIC
    assert gripper_joint_positions(0.5)["left_inner_finger_joint"] == -0.5
    with pytest.raises(AssetError):
        gripper_joint_positions(math.nan)


# --- the loaders ---------------------------------------------------------------------------


def test_loads_in_pybullet(bullet: tuple[int, int, dict[str, int], dict[str, int]]) -> None:
    cid, body, joints, links = bullet
    for name in (*ARM_JOINT_NAMES, GRIPPER_DRIVER_JOINT, *GRIPPER_MIMIC):
        assert p.getJointInfo(body, joints[name], physicsClientId=cid)[2] == p.JOINT_REVOLUTE
    for name in (TOOL0_LINK, TCP_LINK, GRIPPER_BASE_LINK, *FINGER_PAD_LINKS):
        assert name in links


def test_no_pybullet_link_has_the_default_unit_mass() -> None:
    cid = p.connect(p.DIRECT)
    try:
        # Floating base, so that the base link reports its own mass too.
        body = p.loadURDF(str(combined_urdf_path()), useFixedBase=False, physicsClientId=cid)
        masses = {-1: p.getDynamicsInfo(body, -1, physicsClientId=cid)[0]}
        for j in range(p.getNumJoints(body, physicsClientId=cid)):
            masses[j] = p.getDynamicsInfo(body, j, physicsClientId=cid)[0]
    finally:
        p.disconnect(physicsClientId=cid)
    bad = {j: m for j, m in masses.items() if m == pytest.approx(1.0)}
    assert not bad, f"links with PyBullet's 1 kg default: {bad}"
    assert 18.0 < sum(masses.values()) < 23.0  # UR5e ~20.6 kg + gripper ~0.9 kg


def test_loads_in_pinocchio() -> None:
    path = str(combined_urdf_path())
    model = pin.buildModelFromUrdf(path)
    assert model.nq == 12  # 6 arm + finger_joint + 5 mimic joints as free joints
    mimic = pin.buildModelFromUrdf(path, mimic=True)
    assert mimic.nq == 7  # mimic joints follow finger_joint
    for name in (TOOL0_LINK, TCP_LINK, *FINGER_PAD_LINKS):
        assert model.existFrame(name)
    assert pin.buildModelFromXML(combined_urdf_string()).nq == 12


def test_loads_in_yourdfpy_and_agrees_with_pinocchio() -> None:
    import yourdfpy

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        urdf = yourdfpy.URDF.load(str(combined_urdf_path()), load_meshes=False)
    assert TCP_LINK in urdf.link_map
    assert set(urdf.actuated_joint_names) == {*ARM_JOINT_NAMES, GRIPPER_DRIVER_JOINT}
    model = pin.buildModelFromXML(combined_urdf_string())
    data = model.createData()
    q = pin.neutral(model)
    q[:6] = [0.3, -1.2, 1.1, -1.4, -1.6, 0.7]
    pin.framesForwardKinematics(model, data, q)
    urdf.update_cfg(dict(zip(ARM_JOINT_NAMES, q[:6], strict=True)))
    T_y = urdf.get_transform(TCP_LINK, "base_link")
    T_p = data.oMf[model.getFrameId(TCP_LINK)].homogeneous
    assert np.allclose(T_y, T_p, atol=1e-9)


def test_yourdfpy_loads_every_visual_mesh() -> None:
    import yourdfpy

    n_visuals = len(ET.fromstring(combined_urdf_string()).findall("link/visual"))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        urdf = yourdfpy.URDF.load(
            str(combined_urdf_path()), build_scene_graph=True, load_meshes=True
        )
    assert urdf.validate()
    # Multi-material OBJ files load as several geometries each.
    assert urdf.scene is not None and len(urdf.scene.geometry) >= n_visuals


# --- where the gripper and tcp are ---------------------------------------------------------


def test_gripper_mount_transform(bullet: tuple[int, int, dict[str, int], dict[str, int]]) -> None:
    T_tool0 = _link_T(bullet, TOOL0_LINK)
    T_grip = _link_T(bullet, GRIPPER_BASE_LINK)
    T_tcp = _link_T(bullet, TCP_LINK)
    expected = translation(0, 0, COUPLING_OFFSET) @ rot_z(math.pi / 2)
    assert np.allclose(np.linalg.inv(T_tool0) @ T_grip, expected, atol=1e-6)
    assert np.allclose(
        np.linalg.inv(T_grip) @ T_tcp, translation(0, 0, TCP_Z_IN_GRIPPER), atol=1e-6
    )


@pytest.mark.parametrize(
    ("finger", "pad_z", "gap"),
    [(GRIPPER_OPEN, PAD_CENTRE_Z_OPEN, 0.086), (GRIPPER_CLOSED, PAD_CENTRE_Z_CLOSED, 0.0014)],
)
def test_tcp_lies_between_the_finger_pads(
    bullet: tuple[int, int, dict[str, int], dict[str, int]], finger: float, pad_z: float, gap: float
) -> None:
    _set_gripper(bullet, finger)
    try:
        T_grip = _link_T(bullet, GRIPPER_BASE_LINK)
        G_inv = np.linalg.inv(T_grip)
        pads = [(G_inv @ _link_T(bullet, name))[:3, 3] for name in FINGER_PAD_LINKS]
        tcp = (G_inv @ _link_T(bullet, TCP_LINK))[:3, 3]
    finally:
        _set_gripper(bullet, GRIPPER_OPEN)
    left, right = pads
    mid = 0.5 * (left + right)
    # Pads face each other across the gripper's x axis, symmetric about its centre line.
    assert abs(left[1]) < 1e-4 and abs(right[1]) < 1e-4
    assert np.allclose(mid[:2], 0.0, atol=1e-4)
    assert mid[2] == pytest.approx(pad_z, abs=5e-5)
    # Gap between the pad surfaces (each pad is 6.35 mm thick along the closing axis).
    assert abs(right[0] - left[0]) - PAD_SIZE[1] == pytest.approx(gap, abs=1.5e-3)
    # The tcp is on the centre line, between the pads and inside their 37.5 mm height.
    assert np.allclose(tcp[:2], 0.0, atol=1e-9)
    assert min(left[0], right[0]) < tcp[0] < max(left[0], right[0])
    assert abs(tcp[2] - mid[2]) < PAD_SIZE[2] / 2 - 0.01


def test_holds_a_pose_and_closes_under_gravity() -> None:
    """Inertials are sane: position control holds the arm and drives the gripper (mimic by hand)."""
    from robots.kinematics import HOME_Q

    cid = p.connect(p.DIRECT)
    try:
        p.setGravity(0, 0, -9.81, physicsClientId=cid)
        body = p.loadURDF(
            str(combined_urdf_path()),
            useFixedBase=True,
            flags=p.URDF_USE_INERTIA_FROM_FILE,
            physicsClientId=cid,
        )
        joints = {
            p.getJointInfo(body, j, physicsClientId=cid)[1].decode(): j
            for j in range(p.getNumJoints(body, physicsClientId=cid))
        }
        target = dict(zip(ARM_JOINT_NAMES, HOME_Q.tolist(), strict=True))
        for name, v in target.items():
            p.resetJointState(body, joints[name], v, physicsClientId=cid)
        target.update(gripper_joint_positions(GRIPPER_CLOSED))
        for name, v in target.items():
            force = 150.0 if name in ARM_JOINT_NAMES else 20.0
            p.setJointMotorControl2(
                body,
                joints[name],
                p.POSITION_CONTROL,
                targetPosition=v,
                force=force,
                physicsClientId=cid,
            )
        for _ in range(480):  # 2 s at 240 Hz
            p.stepSimulation(physicsClientId=cid)
        err = {
            n: abs(p.getJointState(body, joints[n], physicsClientId=cid)[0] - v)
            for n, v in target.items()
        }
    finally:
        p.disconnect(physicsClientId=cid)
    assert max(err.values()) < 1e-3, err
