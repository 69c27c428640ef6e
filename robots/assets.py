"""One combined URDF: UR5e arm + Robotiq UR coupling + Robotiq 2F-85 gripper + a ``tcp`` frame.

Built by code from the URDFs and meshes that the ``airo-models`` package installs; mesh paths
are rewritten as absolute paths into that installed package (nothing is copied, nothing is
downloaded). The result loads in PyBullet, pinocchio and yourdfpy.

Frames (all from the airo-models / ROS-Industrial conventions):

* ``base_link``: robot base on the table, REP-103 (x forward, z up). FreeGrasp puts it at the
  world origin. The UR controller's "Base" frame (= DH frame 0) is ``base``, rotated by pi
  about z from ``base_link``.
* ``tool0``: UR flange/tool frame (= DH frame 6), z out of the flange.
* ``robotiq_coupling``: Robotiq UR coupling (GRP-ES-CPL-062), bottom face on ``tool0``.
* ``gripper_base_link``: the 2F-85 mounting face, ``T_tool0_gripper = Trans(0, 0, 0.0111 m)
  Rot_z(pi/2)``: 13.9 mm coupling minus the 2.8 mm spigot of the gripper base that sits inside
  it (the same 11.1 mm the Robotiq ROS description uses). The gripper's x axis is the finger
  closing direction, z the approach direction; rotating by pi/2 about z puts the closing
  direction along ``tool0`` y (as airo-drake mounts it).
* ``tcp``: on the gripper's centre line (midway between the two pads), at the height of the pad
  centres, averaged over the open and closed gripper (see :data:`TCP_Z_IN_GRIPPER`); same
  orientation as ``gripper_base_link`` (z approach, x closing direction).

Changes to the source files: Drake extension tags are dropped, transmissions are dropped,
gripper links/joints that clash with the arm's (``base_link``, ``base_link_inertia``) get a
``gripper_`` prefix, the gripper's internal ``-1.57`` rad yaw is made exactly ``-pi/2``, and
links without ``<inertial>`` (frames, finger pads) get small ones, since PyBullet gives such
links 1 kg. Joint names used by PyBullet control are kept: ``finger_joint`` drives the
gripper (0 = open, 0.8 = closed); the others follow :data:`GRIPPER_MIMIC`.
"""

from __future__ import annotations

import functools
import hashlib
import math
import os
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

from robots.errors import AssetError
from scenes.files import atomic_write_text

ROBOT_NAME = "ur5e_robotiq_2f_85"

ARM_JOINT_NAMES: tuple[str, ...] = (
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
)
"""The six UR5e joints, base to wrist."""

BASE_LINK = "base_link"
TOOL0_LINK = "tool0"
GRIPPER_BASE_LINK = "gripper_base_link"
TCP_LINK = "tcp"
FINGER_PAD_LINKS: tuple[str, str] = ("left_inner_finger_pad", "right_inner_finger_pad")

GRIPPER_DRIVER_JOINT = "finger_joint"
GRIPPER_OPEN = 0.0
"""``finger_joint`` position [rad] of the open gripper (about 86 mm between the pads)."""
GRIPPER_CLOSED = 0.8
"""``finger_joint`` position [rad] of the fully closed gripper."""
GRIPPER_MIMIC: dict[str, float] = {
    "right_outer_knuckle_joint": 1.0,
    "left_inner_knuckle_joint": 1.0,
    "right_inner_knuckle_joint": 1.0,
    "left_inner_finger_joint": -1.0,
    "right_inner_finger_joint": -1.0,
}
"""Mimic multipliers (offset 0) of the gripper joints that follow ``finger_joint``.
PyBullet ignores ``<mimic>``, so a simulator must drive these joints itself."""

COUPLING_OFFSET = 0.0111
"""Distance [m] from ``tool0`` to ``gripper_base_link`` along ``tool0`` z."""
COUPLING_THICKNESS = 0.0139
"""Height [m] of the Robotiq UR coupling (its mesh spans z = -6.95 mm .. 6.95 mm)."""

PAD_CENTRE_Z_OPEN = 0.130324
"""Height [m] of the finger-pad centres above ``gripper_base_link``, gripper open."""
PAD_CENTRE_Z_CLOSED = 0.144255
"""Height [m] of the finger-pad centres above ``gripper_base_link``, gripper closed."""
TCP_Z_IN_GRIPPER = 0.5 * (PAD_CENTRE_Z_OPEN + PAD_CENTRE_Z_CLOSED)
"""Height [m] of ``tcp`` above ``gripper_base_link``. The 2F-85 linkage lifts the pads by
14 mm while closing; the mean of the two pad-centre heights stays inside the 37.5 mm pads
(11.8 mm from either pad end) for every opening, so an object centred on the tcp is pinched
by the pads whatever its width. ``T_tool0_tcp`` z = 0.0111 + 0.13729 = 0.14839 m."""

_DRAKE_NS = "http://drake.mit.edu"
_INERTIAL_FRAME = (1e-3, 1e-7)  # mass [kg], principal inertia [kg m^2] of a bare frame link
_PAD_MASS = 0.005  # [kg]
_COUPLING_MASS = 0.1  # [kg]


def airo_models_dir() -> Path:
    """Directory of the installed ``airo_models`` package."""
    try:
        import airo_models
    except ImportError as exc:  # pragma: no cover - dependency of the project
        raise AssetError(
            "the airo-models package is not installed: pip install airo-models"
        ) from exc
    return Path(airo_models.__file__).resolve().parent


def ur5e_urdf_path() -> Path:
    """The airo-models UR5e URDF."""
    return airo_models_dir() / "arms" / "ur5e" / "ur5e.urdf"


def robotiq_2f_85_urdf_path() -> Path:
    """The airo-models Robotiq 2F-85 URDF."""
    return airo_models_dir() / "grippers" / "robotiq_2f_85" / "urdf" / "robotiq_2f_85.urdf"


def coupling_mesh_path() -> Path:
    """The Robotiq UR coupling mesh shipped with the airo-models 2F-85 (units: mm)."""
    return (
        airo_models_dir()
        / "grippers"
        / "robotiq_2f_85"
        / "meshes"
        / "visual"
        / "robotiq_gripper_coupling.obj"
    )


def gripper_joint_positions(finger: float) -> dict[str, float]:
    """Positions [rad] of ``finger_joint`` and every mimic joint for a driver position ``finger``."""
    if not math.isfinite(finger):
        raise AssetError(f"finger_joint position must be finite, got {finger}")
    out = {GRIPPER_DRIVER_JOINT: float(finger)}
    out.update({name: m * float(finger) for name, m in GRIPPER_MIMIC.items()})
    return out


# ---------------------------------------------------------------------------------------------
# XML helpers


def _read_urdf(path: Path) -> ET.Element:
    """Parse a URDF, tolerating and then dropping undeclared ``drake:`` tags and attributes."""
    if not path.is_file():
        raise AssetError(f"URDF not found: {path} (is airo-models installed completely?)")
    text = path.read_text(encoding="utf-8")
    if "drake:" in text and "xmlns:drake" not in text:
        # Declare the prefix so a strict XML parser accepts the file; the tags go below.
        text = text.replace("<robot ", f'<robot xmlns:drake="{_DRAKE_NS}" ', 1)
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise AssetError(f"cannot parse {path}: {exc}") from exc
    _strip_namespace(root, _DRAKE_NS)
    for mesh in root.iter("mesh"):
        fn = mesh.get("filename", "")
        if fn.startswith("package://") or fn.startswith("file://"):
            raise AssetError(f"{path}: unsupported mesh URI {fn!r}")
        abs_fn = Path(os.path.normpath(path.parent / fn))
        if not abs_fn.is_file():
            raise AssetError(f"{path}: mesh {fn!r} not found at {abs_fn}")
        mesh.set("filename", str(abs_fn))
    return root


def _strip_namespace(elem: ET.Element, ns: str) -> None:
    """Remove, recursively, child elements and attributes in namespace ``ns``."""
    prefix = "{" + ns + "}"
    for key in [k for k in elem.attrib if k.startswith(prefix)]:
        del elem.attrib[key]
    for child in list(elem):
        if isinstance(child.tag, str) and child.tag.startswith(prefix):
            elem.remove(child)
        else:
            _strip_namespace(child, ns)


def _fmt(*values: float) -> str:
    return " ".join(repr(float(v)) for v in values)


def _inertial(
    mass: float,
    ixx: float,
    iyy: float,
    izz: float,
    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> ET.Element:
    inertial = ET.Element("inertial")
    ET.SubElement(inertial, "origin", xyz=_fmt(*xyz), rpy="0 0 0")
    ET.SubElement(inertial, "mass", value=_fmt(mass))
    ET.SubElement(
        inertial, "inertia", ixx=_fmt(ixx), ixy="0", ixz="0", iyy=_fmt(iyy), iyz="0", izz=_fmt(izz)
    )
    return inertial


def _box_inertial(mass: float, size: tuple[float, float, float]) -> ET.Element:
    x, y, z = size
    k = mass / 12.0
    return _inertial(mass, k * (y * y + z * z), k * (x * x + z * z), k * (x * x + y * y))


def _frame_inertial() -> ET.Element:
    m, i = _INERTIAL_FRAME
    return _inertial(m, i, i, i)


def _fixed_joint(
    name: str, parent: str, child: str, xyz: tuple[float, ...], rpy: tuple[float, ...]
) -> ET.Element:
    j = ET.Element("joint", name=name, type="fixed")
    ET.SubElement(j, "origin", xyz=_fmt(*xyz), rpy=_fmt(*rpy))
    ET.SubElement(j, "parent", link=parent)
    ET.SubElement(j, "child", link=child)
    return j


def _coupling_link() -> ET.Element:
    link = ET.Element("link", name="robotiq_coupling")
    half = COUPLING_THICKNESS / 2.0
    vis = ET.SubElement(link, "visual")
    ET.SubElement(vis, "origin", xyz=_fmt(0, 0, half), rpy="0 0 0")
    geom = ET.SubElement(vis, "geometry")
    ET.SubElement(geom, "mesh", filename=str(coupling_mesh_path()), scale="0.001 0.001 0.001")
    mat = ET.SubElement(vis, "material", name="coupling_black")
    ET.SubElement(mat, "color", rgba="0.1 0.1 0.1 1")
    col = ET.SubElement(link, "collision")
    ET.SubElement(col, "origin", xyz=_fmt(0, 0, half), rpy="0 0 0")
    ET.SubElement(
        ET.SubElement(col, "geometry"), "cylinder", radius="0.0375", length=_fmt(2 * half)
    )
    r = 0.0375
    m = _COUPLING_MASS
    i_xy = m * (3 * r * r + (2 * half) ** 2) / 12.0
    link.append(_inertial(m, i_xy, i_xy, 0.5 * m * r * r, (0.0, 0.0, half)))
    return link


# ---------------------------------------------------------------------------------------------
# The combined description


def _build_combined() -> ET.Element:
    arm = _read_urdf(ur5e_urdf_path())
    grip = _read_urdf(robotiq_2f_85_urdf_path())

    robot = ET.Element("robot", name=ROBOT_NAME)
    robot.append(
        ET.Comment(
            " Generated by robots.assets from the airo-models UR5e and Robotiq 2F-85 URDFs. "
            "Do not edit. "
        )
    )

    # --- arm: links and joints as shipped, transmissions dropped.
    for el in arm:
        if el.tag in ("link", "joint"):
            robot.append(el)

    # --- gripper: rename what clashes with the arm.
    rename = {"base_link": GRIPPER_BASE_LINK, "base_link_inertia": "gripper_base_link_inertia"}
    joint_rename = {"base_link_to_base_link_inertia": "gripper_base_link_to_base_link_inertia"}
    for el in grip:
        if el.tag == "link":
            el.set("name", rename.get(el.get("name", ""), el.get("name", "")))
            for stray in el.findall("origin"):  # <origin> directly in <link> is not URDF
                el.remove(stray)
            robot.append(el)
        elif el.tag == "joint":
            name = el.get("name", "")
            el.set("name", joint_rename.get(name, name))
            for tag in ("parent", "child"):
                sub = el.find(tag)
                if sub is not None:
                    sub.set("link", rename.get(sub.get("link", ""), sub.get("link", "")))
            if name == "base_link_to_base_link_inertia":
                origin = el.find("origin")
                if origin is not None:
                    origin.set("rpy", _fmt(0.0, 0.0, -math.pi / 2))
            robot.append(el)

    # --- mounting: tool0 -> coupling -> gripper base -> tcp.
    robot.append(_coupling_link())
    robot.append(
        _fixed_joint("tool0-robotiq_coupling", TOOL0_LINK, "robotiq_coupling", (0, 0, 0), (0, 0, 0))
    )
    robot.append(
        _fixed_joint(
            "robotiq_coupling-gripper_base_link",
            "robotiq_coupling",
            GRIPPER_BASE_LINK,
            (0.0, 0.0, COUPLING_OFFSET),
            (0.0, 0.0, math.pi / 2),
        )
    )
    robot.append(ET.Element("link", name=TCP_LINK))
    robot.append(
        _fixed_joint(
            "tcp_joint", GRIPPER_BASE_LINK, TCP_LINK, (0.0, 0.0, TCP_Z_IN_GRIPPER), (0, 0, 0)
        )
    )

    # --- inertials where the sources have none (PyBullet would assume 1 kg).
    links = {el.get("name"): el for el in robot.findall("link")}
    for name, link in links.items():
        if link.find("inertial") is not None:
            continue
        box = link.find("collision/geometry/box")
        if name in FINGER_PAD_LINKS and box is not None:
            x, y, z = (float(v) for v in box.get("size", "").split())
            link.append(_box_inertial(_PAD_MASS, (x, y, z)))
        else:
            link.append(_frame_inertial())

    _check_tree(robot)
    return robot


def _check_tree(robot: ET.Element) -> None:
    """Raise :class:`AssetError` unless links/joints are unique and form one tree."""
    links = [el.get("name") for el in robot.findall("link")]
    joints = [el.get("name") for el in robot.findall("joint")]
    for kind, names in (("link", links), ("joint", joints)):
        dup = {n for n in names if names.count(n) > 1}
        if dup:
            raise AssetError(f"combined URDF has duplicate {kind} names: {sorted(dup)}")
    children = [j.find("child").get("link") for j in robot.findall("joint")]  # type: ignore[union-attr]
    roots = set(links) - set(children)
    if roots != {BASE_LINK}:
        raise AssetError(
            f"combined URDF must have the single root {BASE_LINK!r}, found {sorted(roots)}"
        )
    missing = {n for n in (TOOL0_LINK, TCP_LINK, *FINGER_PAD_LINKS) if n not in links}
    if missing:
        raise AssetError(f"combined URDF lacks the links {sorted(missing)}")


@functools.cache
def combined_urdf_string() -> str:
    """The combined UR5e + 2F-85 URDF as an XML string (cached; absolute mesh paths)."""
    robot = _build_combined()
    ET.indent(robot, space="  ")
    return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding="unicode") + "\n"


def write_combined_urdf(path: str | os.PathLike[str]) -> Path:
    """Write the combined URDF to ``path`` (atomically) and return it as a :class:`Path`."""
    out = Path(path)
    atomic_write_text(out, combined_urdf_string())
    return out


def default_cache_dir() -> Path:
    """Cache folder: ``$FREEGRASP_CACHE_DIR`` if set, else ``<tmp>/freegrasp-<user id>``."""
    env = os.environ.get("FREEGRASP_CACHE_DIR")
    if env:
        return Path(env)
    uid = os.getuid() if hasattr(os, "getuid") else 0
    return Path(tempfile.gettempdir()) / f"freegrasp-{uid}"


@functools.cache
def _cache_name() -> str:
    digest = hashlib.sha256(combined_urdf_string().encode()).hexdigest()[:12]
    return f"{ROBOT_NAME}-{digest}.urdf"


def combined_urdf_path() -> Path:
    """Path of the combined URDF in :func:`default_cache_dir`, written when missing.

    The file name carries a hash of the contents, so a changed builder or a reinstalled
    airo-models never reuses a stale file; writes are atomic, so concurrent processes are safe.
    """
    path = default_cache_dir() / _cache_name()
    if not path.is_file():
        write_combined_urdf(path)
    return path
