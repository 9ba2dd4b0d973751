"""URDF import and export for serial chains, with the standard library's ElementTree only.

``parse_urdf`` turns the chain from a base link to a tip link into the solver's ``Joint``
list: every moving joint's ``origin`` is the fixed transform from the previous moving
joint's frame (or the base link) to its own frame, with any fixed joints in between folded
in; whatever follows the last moving joint becomes the ``tip`` transform.

``robot_to_urdf`` writes any ``Robot`` (for instance a DH robot) as an equivalent URDF
serial chain, so that other solvers can be given exactly the same kinematics.

A URDF is read the way users bring them, many written for kinematics or simulation only.
Nothing that IK does not need refuses a robot:

* **Joints off the base -> tip chain** are never looked at beyond their parent and child
  links: floating, planar, mimic or malformed joints elsewhere in the tree do not matter.
* **Velocity** ``0``, missing or not a number (common in kinematics-only URDFs) gives a
  ``URDFWarning``; trajectory timing then uses the robot file's ``max_velocity`` or
  ``DEFAULT_MAX_VELOCITY``. An effort of 0 or none gives a warning too (it is not used).
* **Acceleration**: URDF cannot state one; every joint gets ``default_max_acceleration``
  (``DEFAULT_MAX_ACCELERATION``) unless the robot file or a MoveIt ``joint_limits.yaml``
  gives one.
* **Continuous joints** need no ``<limit>``.
* **Soft limits**: a ``<safety_controller soft_lower_limit soft_upper_limit>`` narrows the
  joint's range to the soft limits, as MoveIt does (``soft_limits=False`` turns that off).
  A missing soft attribute leaves that side at the hard limit.
* **A zero range** (``lower == upper``, or neither given, which URDF reads as 0) holds the
  joint at that value, with a warning. A revolute joint with limits beyond
  +-``UNLIMITED`` rad on both sides (such as +-1e16) has none, and is read as continuous.

What is refused, with a ConfigError that names the joint or link and the fix: a mimic,
floating or planar joint *on* the chain (the solver moves independent 1-DOF joints), a
revolute or prismatic joint on the chain with no range at all (no ``<limit>``, no soft
limits and none in the robot file), ``lower > upper``, a zero axis, a link that is not in
the URDF, a tip that is not below the base, a xacro file that was not expanded.
"""
import math
import warnings
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field

import numpy as np

from ..errors import ConfigError, EmptyChainError
from .robot import Joint, xyz_rpy_transform

#: Acceleration limit given to every joint read from a URDF (which cannot state one).
DEFAULT_MAX_ACCELERATION = 10.0
#: Velocity limit [rad/s or m/s] of a joint whose URDF velocity is 0, missing or unusable,
#: when the robot file gives no ``max_velocity``: used only to time trajectories.
DEFAULT_MAX_VELOCITY = 1.0

MOVING = ("revolute", "continuous", "prismatic")
FIXED = "fixed"
UNSUPPORTED = ("floating", "planar")
#: A revolute joint whose limits are both this far out [rad] is read as continuous.
UNLIMITED = 1e3
XACRO_NAMESPACES = ("http://www.ros.org/wiki/xacro", "http://ros.org/wiki/xacro",
                    "http://wiki.ros.org/xacro")


class URDFWarning(UserWarning):
    """A URDF value that IK does not need was missing or unusable; a default is used."""


def _tag(element):
    """Element tag without an XML namespace."""
    return element.tag.rsplit("}", 1)[-1] if isinstance(element.tag, str) else ""


def _namespace(element):
    tag = element.tag if isinstance(element.tag, str) else ""
    return tag[1:].split("}", 1)[0] if tag.startswith("{") else ""


def _children(element, name):
    return [c for c in element if _tag(c) == name and not _namespace(c)]


def _child(element, name):
    found = _children(element, name)
    return found[0] if found else None


def _floats(text, count, what):
    try:
        values = [float(v) for v in text.split()]
    except ValueError:
        values = None
    if values is None or len(values) != count or not all(math.isfinite(v) for v in values):
        raise ConfigError(f"{what} must be {count} finite numbers, got {text!r}",
                          "robot_description")
    return values


def _attr_float(element, key, what):
    text = element.get(key)
    if text is None:
        return None
    return _floats(text, 1, f"{what} {key}")[0]


def _lenient_float(element, key):
    """An attribute IK does not need: its value, or None when missing or not a number."""
    if element is None or element.get(key) is None:
        return None
    try:
        value = float(element.get(key))
    except ValueError:
        return None
    return value if math.isfinite(value) else None


class _UrdfJoint:
    """A <joint> as far as the tree needs it; the rest is read only for chain joints."""
    __slots__ = ("child", "element", "name", "parent", "type")


def _tree_joint(element):
    """Name, type, parent and child of a <joint>, or None when it has no parent or child
    link (such a joint cannot be on any chain, so it is ignored)."""
    j = _UrdfJoint()
    j.element = element
    j.name = element.get("name") or ""
    j.type = element.get("type") or ""
    parent, child = _child(element, "parent"), _child(element, "child")
    j.parent = parent.get("link") if parent is not None else None
    j.child = child.get("link") if child is not None else None
    if not j.parent or not j.child:
        return None
    return j


@dataclass
class UrdfChain:
    """The chain read from a URDF before the robot file's values are applied.

    In ``joints``, ``lower``/``upper`` are NaN where the URDF gives no range and
    ``max_velocity`` is NaN where it gives no usable velocity; ``complete`` fills or
    refuses them. ``notes`` lists what was defaulted, per kind, by joint name.
    """

    joints: list
    tip: np.ndarray
    base_link: str
    tip_link: str
    parents: dict = field(default_factory=dict)   # joint name -> parent link
    notes: dict = field(default_factory=dict)     # kind -> [joint names]

    def note(self, kind, name):
        self.notes.setdefault(kind, []).append(name)


def _moving_joint(j, chain, origin, default_max_acceleration, soft_limits):
    e = j.element
    if not j.name:
        raise ConfigError(f"a <joint> between links {j.parent!r} and {j.child!r} has no "
                          "name; give it name=\"...\"", "robot_description")
    mimic = _child(e, "mimic")
    if mimic is not None:
        raise ConfigError(
            f"joint {j.name!r} on the chain from {chain.base_link!r} to {chain.tip_link!r} "
            f"mimics joint {mimic.get('joint')!r} (a coupled joint, not an independent "
            "one); the solver moves independent joints only. Fix: end the chain before it, "
            f"with tip_link {j.parent!r} (or a link above it), or drop its <mimic> tag",
            "tip_frame")
    axis = np.array([1.0, 0.0, 0.0])  # URDF's default axis
    axis_el = _child(e, "axis")
    if axis_el is not None and axis_el.get("xyz") is not None:
        axis = np.array(_floats(axis_el.get("xyz"), 3, f"joint {j.name!r} axis xyz"))
    norm = float(np.linalg.norm(axis))
    if norm < 1e-12:
        raise ConfigError(f"joint {j.name!r} has a zero axis; give <axis xyz=...> a "
                          "non-zero direction", "robot_description")
    limit = _child(e, "limit")
    velocity = _lenient_float(limit, "velocity")
    if velocity is None or velocity <= 0:
        chain.note("velocity", j.name)
        velocity = math.nan
    if limit is not None and not _lenient_float(limit, "effort"):
        chain.note("effort", j.name)  # 0, missing or unusable; IK and timing ignore it
    if j.type == "continuous":
        lower, upper = -np.inf, np.inf
    else:
        lower = upper = math.nan
        what = f"joint {j.name!r} <limit>"
        if limit is not None:
            lo, hi = _attr_float(limit, "lower", what), _attr_float(limit, "upper", what)
            # URDF: a missing lower or upper attribute means 0.
            lower = 0.0 if lo is None else lo
            upper = 0.0 if hi is None else hi
            if lower > upper:
                raise ConfigError(f"joint {j.name!r}: lower limit {lower} > upper limit "
                                  f"{upper}; swap them in its <limit>, or give "
                                  "lower_limits/upper_limits in the robot file",
                                  "robot_description")
        safety = _child(e, "safety_controller")
        if soft_limits and safety is not None:
            soft_lo = _lenient_float(safety, "soft_lower_limit")
            soft_hi = _lenient_float(safety, "soft_upper_limit")
            lo = soft_lo if math.isnan(lower) else (
                lower if soft_lo is None else max(lower, soft_lo))
            hi = soft_hi if math.isnan(upper) else (
                upper if soft_hi is None else min(upper, soft_hi))
            if lo is not None and hi is not None and lo <= hi:
                if (lo, hi) != (lower, upper):
                    chain.note("soft_limits", j.name)
                lower, upper = lo, hi
            elif soft_lo is not None or soft_hi is not None:
                chain.note("soft_limits_unusable", j.name)
        if lower == upper:
            chain.note("zero_range", j.name)
        if j.type == "revolute" and lower <= -UNLIMITED and upper >= UNLIMITED:
            # e.g. +-1e16 on a rotor: no limit at all, and angles that large have no
            # precision left (one ulp of 1e16 is 2 rad), so it turns as a continuous joint.
            chain.note("unlimited", j.name)
            return Joint(j.name, "continuous", origin, axis / norm, -np.inf, np.inf,
                         velocity, default_max_acceleration)
    return Joint(j.name, j.type, origin, axis / norm, lower, upper, velocity,
                 default_max_acceleration)


def read_chain(xml_text, base_link, tip_link, default_max_acceleration=None,
               soft_limits=True) -> UrdfChain:
    """The chain from ``base_link`` to ``tip_link``, with unknown values left NaN (see
    ``UrdfChain``). Most callers want ``parse_urdf``."""
    if default_max_acceleration is None:
        default_max_acceleration = DEFAULT_MAX_ACCELERATION
    if isinstance(xml_text, bytes):
        xml_text = xml_text.decode("utf-8")
    if not isinstance(xml_text, str) or not xml_text.strip():
        raise ConfigError("the URDF is empty", "robot_description")
    try:
        root = ET.fromstring(xml_text)
    except ET.ParseError as exc:
        raise ConfigError(f"the URDF is not valid XML: {exc}", "robot_description") from exc
    if any(_namespace(el) in XACRO_NAMESPACES for el in root.iter()):
        raise ConfigError("this is a xacro file, not a URDF (it has <xacro:...> elements); "
                          "expand it first: xacro robot.urdf.xacro > robot.urdf",
                          "robot_description")
    if _tag(root) != "robot":
        raise ConfigError(f"the URDF's root element is <{_tag(root)}>, expected <robot>",
                          "robot_description")

    links = {link.get("name") for link in _children(root, "link") if link.get("name")}
    joint_of_child, twice = {}, {}
    for element in _children(root, "joint"):
        j = _tree_joint(element)
        if j is None:
            continue
        if j.child in joint_of_child:
            twice.setdefault(j.child, [joint_of_child[j.child].name]).append(j.name)
        else:
            joint_of_child[j.child] = j
        links.update((j.parent, j.child))

    def known(name, parameter):
        if name not in links:
            if not links:
                robot = f" {root.get('name')!r}" if root.get("name") else ""
                raise ConfigError(f"link {name!r} is not in the URDF: the <robot>{robot} "
                                  "has no links or joints (an empty file, or a stub to be "
                                  "filled by xacro); give the URDF of the robot itself",
                                  parameter)
            some = ", ".join(sorted(links)[:12]) + (", ..." if len(links) > 12 else "")
            raise ConfigError(f"link {name!r} is not in the URDF (links: {some})", parameter)

    known(base_link, "base_frame")
    known(tip_link, "tip_frame")

    # Walk up from the tip until the base.
    path = []
    link = tip_link
    seen = {link}
    while link != base_link:
        if link in twice:
            raise ConfigError(f"link {link!r} is the child of two joints "
                              f"({', '.join(map(repr, twice[link]))}); a URDF must be a "
                              "tree", "robot_description")
        j = joint_of_child.get(link)
        if j is None:
            hint = ""
            if _is_below(joint_of_child, base_link, tip_link):
                hint = f"; {base_link!r} is below {tip_link!r}: swap base_link and tip_link"
            raise ConfigError(f"tip link {tip_link!r} is not a descendant of base link "
                              f"{base_link!r}{hint}", "tip_frame")
        path.append(j)
        link = j.parent
        if link in seen:
            raise ConfigError(f"the URDF has a kinematic loop through link {link!r}",
                              "robot_description")
        seen.add(link)
    path.reverse()

    chain = UrdfChain([], np.eye(4), base_link, tip_link)
    pending = np.eye(4)  # fixed transform since the last moving frame (or the base)
    for j in path:
        if j.type == FIXED:
            pending = pending @ _fixed_origin(j)
        elif j.type in MOVING:
            joint = _moving_joint(j, chain, pending @ _fixed_origin(j),
                                  default_max_acceleration, soft_limits)
            chain.joints.append(joint)
            chain.parents[joint.name] = j.parent
            pending = np.eye(4)
        elif j.type in UNSUPPORTED:
            raise ConfigError(
                f"joint {j.name!r} between {base_link!r} and {tip_link!r} is {j.type} "
                "(more than one degree of freedom); only revolute, continuous, prismatic "
                "and fixed joints can be on the chain. Fix: start the chain after it, with "
                f"base_link {j.child!r} (or a link below it)", "base_frame")
        else:
            raise ConfigError(f"joint {j.name!r} on the chain has unknown type {j.type!r}; "
                              "expected revolute, continuous, prismatic or fixed",
                              "robot_description")
    if not chain.joints:
        raise EmptyChainError(f"the chain from {base_link!r} to {tip_link!r} has no movable "
                              "joint", "tip_frame")
    chain.tip = pending
    return chain


def _fixed_origin(j):
    origin = _child(j.element, "origin")
    xyz, rpy = (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
    if origin is not None:
        if origin.get("xyz") is not None:
            xyz = _floats(origin.get("xyz"), 3, f"joint {j.name!r} origin xyz")
        if origin.get("rpy") is not None:
            rpy = _floats(origin.get("rpy"), 3, f"joint {j.name!r} origin rpy")
    return xyz_rpy_transform(xyz, rpy)


def _is_below(joint_of_child, link, ancestor):
    seen = set()
    while link in joint_of_child and link not in seen:
        seen.add(link)
        link = joint_of_child[link].parent
        if link == ancestor:
            return True
    return False


def _names(names, limit=8):
    shown = ", ".join(names[:limit])
    return shown + (f" and {len(names) - limit} more" if len(names) > limit else "")


def complete(chain: UrdfChain, default_max_velocity=None, warn=True) -> list:
    """Fill what the URDF left open, after the robot file's values have been applied to
    ``chain.joints``: a NaN velocity becomes ``default_max_velocity`` with a URDFWarning;
    a joint still without a range is refused. Returns the joints."""
    if default_max_velocity is None:
        default_max_velocity = DEFAULT_MAX_VELOCITY
    for j in chain.joints:
        if j.type != "continuous" and (math.isnan(j.lower) or math.isnan(j.upper)):
            raise ConfigError(
                f"{j.type} joint {j.name!r} has no range: no <limit lower upper> and no "
                "<safety_controller> soft limits. Fix: add a <limit>, declare it "
                "continuous if it turns freely, or give lower_limits/upper_limits in the "
                "robot file", "robot_description")
    defaulted = [j.name for j in chain.joints if math.isnan(j.max_velocity)]
    for j in chain.joints:
        if math.isnan(j.max_velocity):
            j.max_velocity = float(default_max_velocity)
    if not warn:
        return chain.joints
    on_chain = {j.name for j in chain.joints}
    notes = {k: [n for n in v if n in on_chain] for k, v in chain.notes.items()}
    if defaulted:
        warnings.warn(URDFWarning(
            f"URDF velocity limit 0, missing or unusable on joint(s) {_names(defaulted)}; "
            f"trajectories are timed with {default_max_velocity:g} rad/s (m/s) for them. "
            "IK is not affected. Set max_velocity in the robot file (or a MoveIt "
            "joint_limits.yaml via joint_limits_path) to give the real limits."),
            stacklevel=2)
    effort = notes.get("effort", [])
    if effort:
        warnings.warn(URDFWarning(
            f"URDF effort 0 or missing on joint(s) {_names(effort)}; effort is not used "
            "by IK or trajectory timing, so this only says the URDF may be written for "
            "kinematics alone."), stacklevel=2)
    if notes.get("zero_range"):
        warnings.warn(URDFWarning(
            f"joint(s) {_names(notes['zero_range'])} have lower = upper (URDF reads a "
            "missing lower/upper as 0), so IK holds them there. If such a joint turns "
            "freely, declare it continuous or give lower_limits/upper_limits in the robot "
            "file."), stacklevel=2)
    if notes.get("unlimited"):
        warnings.warn(URDFWarning(
            f"revolute joint(s) {_names(notes['unlimited'])} have limits beyond "
            f"+-{UNLIMITED:g} rad, i.e. none; they are treated as continuous (reported in "
            "(-pi, pi])."), stacklevel=2)
    if notes.get("soft_limits_unusable"):
        warnings.warn(URDFWarning(
            f"<safety_controller> soft limits of joint(s) "
            f"{_names(notes['soft_limits_unusable'])} leave no range inside the hard "
            "limits; the hard limits are used."), stacklevel=2)
    return chain.joints


def parse_urdf(xml_text, base_link, tip_link, default_max_acceleration=None,
               default_max_velocity=None, soft_limits=True):
    """The serial chain from ``base_link`` to ``tip_link`` of a URDF document.

    Returns ``(joints, tip)``: the moving joints as ``robot.Joint`` objects, in order from
    the base, and the fixed 4x4 transform from the last moving joint's frame to
    ``tip_link``. Fixed joints are folded into the next moving joint's origin (or into
    ``tip``). Limits come from ``<limit>``, narrowed by ``<safety_controller>`` soft limits
    unless ``soft_limits`` is False; velocities from ``<limit velocity>`` (or
    ``default_max_velocity``, with a URDFWarning); accelerations are
    ``default_max_acceleration`` (URDF has none). Raises ConfigError (EmptyChainError if no
    joint in the chain moves).
    """
    chain = read_chain(xml_text, base_link, tip_link, default_max_acceleration, soft_limits)
    return complete(chain, default_max_velocity), chain.tip


# -- export ---------------------------------------------------------------------------------
def matrix_rpy(R):
    """URDF roll-pitch-yaw of a rotation matrix, inverse of ``robot.rpy_matrix``.

    Yaw and pitch come from the first column; roll is then read from what remains,
    Ry(pitch)^T Rz(yaw)^T R = Rx(roll), which stays accurate near pitch = +-pi/2 (where
    only roll -+ yaw is defined and yaw is arbitrary).
    """
    R = np.asarray(R, dtype=float)
    yaw = math.atan2(R[1, 0], R[0, 0])
    pitch = math.atan2(-R[2, 0], math.hypot(R[0, 0], R[1, 0]))
    cy, sy = math.cos(yaw), math.sin(yaw)
    cp, sp = math.cos(pitch), math.sin(pitch)
    # Rows 1 and 2 of Ry(pitch)^T Rz(yaw)^T, applied to R's columns 1 and 2.
    row1 = np.array([-sy, cy, 0.0])
    row2 = np.array([sp * cy, sp * sy, cp])
    roll = math.atan2(row2 @ R[:, 1], row1 @ R[:, 1])
    return roll, pitch, yaw


def _fmt(values):
    return " ".join(repr(float(v) + 0.0) for v in values)


def _origin(parent, T):
    ET.SubElement(parent, "origin", xyz=_fmt(T[:3, 3]), rpy=_fmt(matrix_rpy(T[:3, :3])))


def robot_to_urdf(robot, name=None, effort=0.0):
    """A URDF document (str) describing ``robot`` as a serial chain.

    Links are ``robot.base_frame``, one link per joint (named after the joint) and
    ``robot.tip_frame``, joined by a fixed joint carrying ``robot.tip``. Joint limits and
    velocities are written; URDF has no acceleration, so the accelerations are recorded in
    an XML comment only. ``effort`` (URDF requires the attribute) is not modelled here and
    is written as given, 0 by default.
    """
    base, tip = str(robot.base_frame), str(robot.tip_frame)
    if base == tip:
        raise ConfigError("base_frame and tip_frame must differ for a URDF", "tip_frame")
    used = {base, tip}
    link_names = []
    for j in robot.joints:
        candidate, k = f"{j.name}_link", 1
        while candidate in used:
            candidate, k = f"{j.name}_link{k}", k + 1
        used.add(candidate)
        link_names.append(candidate)
    tip_joint, k = f"{tip}_fixed_joint", 1
    while tip_joint in {j.name for j in robot.joints}:
        tip_joint, k = f"{tip}_fixed_joint{k}", k + 1

    root = ET.Element("robot", name=str(name or robot.name))
    root.append(ET.Comment(
        " Written by ros2_residual_ik.model.urdf.robot_to_urdf. Acceleration limits (not "
        "expressible in URDF): " + ", ".join(f"{j.name}={float(a)!r}" for j, a in
                                             zip(robot.joints, robot.max_acceleration,
                                                 strict=False))
        + " "))
    for link in [base] + link_names + [tip]:
        ET.SubElement(root, "link", name=link)
    parent = base
    for i, j in enumerate(robot.joints):
        element = ET.SubElement(root, "joint", name=j.name, type=j.type)
        _origin(element, robot.origins[i])
        ET.SubElement(element, "parent", link=parent)
        ET.SubElement(element, "child", link=link_names[i])
        ET.SubElement(element, "axis", xyz=_fmt(robot.axes[i]))
        limit = {"effort": repr(float(effort)), "velocity": repr(float(robot.max_velocity[i]))}
        if j.type != "continuous":
            limit["lower"] = repr(float(robot.lower[i]))
            limit["upper"] = repr(float(robot.upper[i]))
        ET.SubElement(element, "limit", limit)
        parent = link_names[i]
    element = ET.SubElement(root, "joint", name=tip_joint, type="fixed")
    _origin(element, robot.tip)
    ET.SubElement(element, "parent", link=parent)
    ET.SubElement(element, "child", link=tip)
    ET.indent(root)
    return '<?xml version="1.0"?>\n' + ET.tostring(root, encoding="unicode") + "\n"
