"""A URDF file read into plain values, with limits: the links (inertials, collision shapes),
the joints (type, parent, child, origin, axis, limits), and the kinematic tree they form.

The XML is parsed by ``defusedxml`` (no DTD, no entities, no external references: a
"billion laughs" or an external-entity file is refused, not expanded), after a size limit and
before a depth and element-count limit. Every error is a :class:`UrdfError` naming the link
or joint (``joint r_knee.limit.effort``) and quoting at most a short piece of the input.

Frames follow the URDF specification: a joint's ``origin`` places the child link's frame in
the parent's, ``rpy`` is roll about x, then pitch about y, then yaw about z, all about the
parent's fixed axes (R = Rz(yaw) Ry(pitch) Rx(roll)), and the ``axis`` is in the child's
(the joint's) frame. Lengths m, masses kg, inertias kg m^2, angles rad.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .documents import clip, quote
from .errors import InputError

#: what one URDF may cost (CAD exports of a humanoid run to ~1 MB; their meshes are separate files)
MAX_BYTES = 16 * 1024 * 1024
MAX_ELEMENTS = 200_000
MAX_DEPTH = 24
MAX_LINKS = 2000
#: the joint kinds of the URDF specification
JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed", "floating", "planar")
MOVING = ("revolute", "continuous", "prismatic")


class UrdfError(InputError):
    """A URDF that cannot be read or used; ``field`` names the link or joint."""


@dataclass(frozen=True)
class Inertial:
    mass_kg: float
    origin: np.ndarray  # (4, 4) of the COM frame in the link's
    inertia_kg_m2: np.ndarray  # (3, 3) about the COM, in the COM frame's axes


@dataclass(frozen=True)
class Shape:
    """One collision (or visual) geometry: ``kind`` box / cylinder / sphere / mesh, in the
    link's frame at ``origin``; ``size`` (3,) box edges, (radius, length) or (radius,);
    ``filename`` and ``scale`` for a mesh."""

    kind: str
    origin: np.ndarray
    size: tuple[float, ...] = ()
    filename: str | None = None
    scale: tuple[float, float, float] = (1.0, 1.0, 1.0)


@dataclass(frozen=True)
class Link:
    name: str
    inertial: Inertial | None
    collisions: tuple[Shape, ...] = ()
    visuals: tuple[Shape, ...] = ()


@dataclass(frozen=True)
class Limit:
    lower: float | None
    upper: float | None
    effort: float | None
    velocity: float | None


@dataclass(frozen=True)
class Joint:
    name: str
    type: str
    parent: str
    child: str
    origin: np.ndarray  # (4, 4) child frame in the parent's at q = 0
    axis: np.ndarray  # (3,) unit, in the child's frame
    limit: Limit | None
    mimic: str | None = None

    @property
    def moving(self) -> bool:
        return self.type in MOVING


@dataclass(frozen=True)
class UrdfRobot:
    """The file's robot: ``links`` and ``joints`` by name, the ``root`` link, and for each
    link the joint that carries it (``parent_joint``) and the joints it carries (``children``)."""

    name: str
    links: dict[str, Link]
    joints: dict[str, Joint]
    root: str
    parent_joint: dict[str, str]
    children: dict[str, tuple[str, ...]] = field(default_factory=dict)

    def path_from_root(self, link: str) -> list[str]:
        """The joints from the root down to ``link``, in order."""
        out = []
        while link in self.parent_joint:
            j = self.parent_joint[link]
            out.append(j)
            link = self.joints[j].parent
        return out[::-1]

    def subtree(self, link: str) -> list[str]:
        """``link`` and every link below it."""
        out, todo = [], [link]
        while todo:
            name = todo.pop()
            out.append(name)
            todo.extend(self.joints[j].child for j in self.children.get(name, ()))
        return out

    def link_poses(self, q: dict[str, float] | None = None) -> dict[str, np.ndarray]:
        """(4, 4) pose of every link in the root's frame, the moving joints at ``q`` [rad or m]
        (missing ones at 0)."""
        q = q or {}
        poses = {self.root: np.eye(4)}
        todo = [self.root]
        while todo:
            parent = todo.pop()
            for name in self.children.get(parent, ()):
                j = self.joints[name]
                poses[j.child] = poses[parent] @ j.origin @ joint_motion(j, q.get(name, 0.0))
                todo.append(j.child)
        return poses


def rpy_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """URDF's rpy: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr, cp, sp, cy, sy = (math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch), math.cos(yaw),
                              math.sin(yaw))
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def axis_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    """(3, 3) rotation by ``angle`` about the unit ``axis`` (Rodrigues)."""
    x, y, z = axis
    c, s = math.cos(angle), math.sin(angle)
    k = np.array([[0, -z, y], [z, 0, -x], [-y, x, 0]])
    return np.eye(3) + s * k + (1 - c) * (k @ k)


def joint_motion(joint: Joint, q: float) -> np.ndarray:
    """(4, 4) the child's motion in the joint frame at position ``q``."""
    out = np.eye(4)
    if joint.type in ("revolute", "continuous"):
        out[:3, :3] = axis_angle(joint.axis, q)
    elif joint.type == "prismatic":
        out[:3, 3] = joint.axis * q
    return out


def _count(n: int) -> str:
    return "a number" if n == 1 else f"{n} numbers"


def _numbers(text: str | None, n: int, where: str, default: tuple[float, ...] | None = None) -> tuple[float, ...]:
    if text is None:
        if default is None:
            raise UrdfError(where, "missing")
        return default
    parts = text.split()
    try:
        values = tuple(float(p) for p in parts)
    except ValueError:
        raise UrdfError(where, f"expected {_count(n)}, got {quote(clip(text, 60))}") from None
    if len(values) != n:
        raise UrdfError(where, f"expected {_count(n)}, got {len(values)}: {quote(clip(text, 60))}")
    if not all(math.isfinite(v) for v in values):
        raise UrdfError(where, f"must be finite numbers, got {quote(clip(text, 60))}")
    return values


def _number(el, attr: str, where: str, required: bool = True) -> float | None:
    text = el.get(attr) if el is not None else None
    if text is None:
        if required:
            raise UrdfError(f"{where}.{attr}", "missing")
        return None
    return _numbers(text, 1, f"{where}.{attr}")[0]


def _origin(el, where: str) -> np.ndarray:
    out = np.eye(4)
    o = el.find("origin") if el is not None else None
    if o is not None:
        out[:3, 3] = _numbers(o.get("xyz"), 3, f"{where}.origin.xyz", (0.0, 0.0, 0.0))
        out[:3, :3] = rpy_matrix(*_numbers(o.get("rpy"), 3, f"{where}.origin.rpy", (0.0, 0.0, 0.0)))
    return out


def _inertial(el, where: str) -> Inertial | None:
    i = el.find("inertial")
    if i is None:
        return None
    mass = _number(i.find("mass"), "value", f"{where}.inertial.mass")
    if i.find("mass") is None:
        raise UrdfError(f"{where}.inertial.mass", "missing")
    if not mass >= 0:
        raise UrdfError(f"{where}.inertial.mass", f"must be >= 0, got {mass:g}")
    t = i.find("inertia")
    if t is None:
        raise UrdfError(f"{where}.inertial.inertia", "missing")
    v = {k: _number(t, k, f"{where}.inertial.inertia") for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
    inertia = np.array([[v["ixx"], v["ixy"], v["ixz"]], [v["ixy"], v["iyy"], v["iyz"]], [v["ixz"], v["iyz"], v["izz"]]])
    return Inertial(float(mass), _origin(i, f"{where}.inertial"), inertia)


def _shapes(el, tag: str, where: str) -> tuple[Shape, ...]:
    out = []
    for k, c in enumerate(el.findall(tag)):
        at = f"{where}.{tag}[{k}]"
        g = c.find("geometry")
        if g is None or len(g) == 0:
            raise UrdfError(f"{at}.geometry", "missing")
        shape = g[0]
        origin = _origin(c, at)
        if shape.tag == "box":
            size = _numbers(shape.get("size"), 3, f"{at}.geometry.box.size")
            if min(size) <= 0:
                raise UrdfError(f"{at}.geometry.box.size", f"every edge must be > 0, got {size}")
            out.append(Shape("box", origin, size))
        elif shape.tag == "cylinder":
            out.append(Shape("cylinder", origin, (_number(shape, "radius", f"{at}.geometry.cylinder"),
                                                  _number(shape, "length", f"{at}.geometry.cylinder"))))
        elif shape.tag == "sphere":
            out.append(Shape("sphere", origin, (_number(shape, "radius", f"{at}.geometry.sphere"),)))
        elif shape.tag == "mesh":
            filename = shape.get("filename")
            if not filename:
                raise UrdfError(f"{at}.geometry.mesh.filename", "missing")
            scale = _numbers(shape.get("scale"), 3, f"{at}.geometry.mesh.scale", (1.0, 1.0, 1.0))
            out.append(Shape("mesh", origin, (), clip(filename, 500), scale))
        else:
            raise UrdfError(f"{at}.geometry", f"unknown shape {quote(clip(shape.tag, 40))}")
    return tuple(out)


def _joint(el, links: dict) -> Joint:
    name = el.get("name")
    if not name:
        raise UrdfError("joint", "a joint without a name")
    where = f"joint {clip(name, 80)}"
    kind = el.get("type")
    if kind not in JOINT_TYPES:
        raise UrdfError(f"{where}.type", f"must be one of {', '.join(JOINT_TYPES)}, got {quote(clip(kind or '', 40))}")
    ends = {}
    for end in ("parent", "child"):
        e = el.find(end)
        link = e.get("link") if e is not None else None
        if not link:
            raise UrdfError(f"{where}.{end}", "missing")
        if link not in links:
            raise UrdfError(f"{where}.{end}", f"no link named {quote(clip(link, 80))}")
        ends[end] = link
    axis = np.array(_numbers(el.find("axis").get("xyz") if el.find("axis") is not None else None, 3,
                             f"{where}.axis.xyz", (1.0, 0.0, 0.0)))
    if el.find("axis") is not None and kind in MOVING:
        norm = float(np.linalg.norm(axis))
        if not norm > 1e-9:
            raise UrdfError(f"{where}.axis.xyz", "must not be zero")
        axis = axis / norm
    limit = None
    lim = el.find("limit")
    if lim is not None:
        limit = Limit(*(_number(lim, k, f"{where}.limit", required=False) for k in ("lower", "upper", "effort",
                                                                                       "velocity")))
    mimic = el.find("mimic")
    return Joint(name, kind, ends["parent"], ends["child"], _origin(el, where), axis, limit,
                 mimic.get("joint") if mimic is not None else None)


def _check_depth(root) -> None:
    todo, count = [(root, 1)], 0
    while todo:
        el, depth = todo.pop()
        count += 1
        if depth > MAX_DEPTH:
            raise UrdfError("", f"nesting deeper than {MAX_DEPTH} elements")
        if count > MAX_ELEMENTS:
            raise UrdfError("", f"more than {MAX_ELEMENTS} elements")
        todo.extend((child, depth + 1) for child in el)


def parse_urdf(text: str | bytes, what: str = "URDF") -> UrdfRobot:
    """The robot of a URDF document (module doc). Raises :class:`UrdfError`."""
    from defusedxml import DefusedXmlException
    from defusedxml.ElementTree import ParseError, fromstring

    if len(text) > MAX_BYTES:
        raise UrdfError("", f"{what} is larger than {MAX_BYTES // (1024 * 1024)} MB")
    try:
        root = fromstring(text, forbid_dtd=True, forbid_entities=True, forbid_external=True)
    except DefusedXmlException as e:
        raise UrdfError("", f"{what} is refused: {type(e).__name__} (DTDs, entities and external references "
                            "are not read)") from None
    except ParseError as e:
        raise UrdfError("", f"{what} is not well-formed XML: {clip(str(e), 120)}") from None
    _check_depth(root)
    if root.tag != "robot":
        raise UrdfError("", f"the top element must be <robot>, got <{clip(root.tag, 40)}>")
    links: dict[str, Link] = {}
    for el in root.findall("link"):
        name = el.get("name")
        if not name:
            raise UrdfError("link", "a link without a name")
        where = f"link {clip(name, 80)}"
        if name in links:
            raise UrdfError(where, "defined twice")
        links[name] = Link(name, _inertial(el, where), _shapes(el, "collision", where), _shapes(el, "visual", where))
        if len(links) > MAX_LINKS:
            raise UrdfError("", f"more than {MAX_LINKS} links")
    if not links:
        raise UrdfError("", "no <link> in the file")
    joints: dict[str, Joint] = {}
    parent_joint: dict[str, str] = {}
    children: dict[str, list[str]] = {}
    for el in root.findall("joint"):
        j = _joint(el, links)
        if j.name in joints:
            raise UrdfError(f"joint {clip(j.name, 80)}", "defined twice")
        if j.child in parent_joint:
            raise UrdfError(f"joint {clip(j.name, 80)}.child",
                            f"link {clip(j.child, 80)} already hangs from joint {clip(parent_joint[j.child], 80)} "
                            "(a link has one parent: the file has a loop or a duplicate)")
        joints[j.name] = j
        parent_joint[j.child] = j.name
        children.setdefault(j.parent, []).append(j.name)
    roots = [name for name in links if name not in parent_joint]
    if len(roots) != 1:
        if not roots:
            raise UrdfError("", "every link has a parent joint: the joints form a loop")
        raise UrdfError("", f"{len(roots)} links have no parent ({', '.join(clip(r, 40) for r in roots[:6])}): "
                            "a URDF is one tree")
    robot = UrdfRobot(root.get("name") or "robot", links, joints, roots[0], parent_joint,
                      {k: tuple(v) for k, v in children.items()})
    reached = set(robot.subtree(roots[0]))
    if len(reached) != len(links):
        loose = sorted(set(links) - reached)
        raise UrdfError(f"link {clip(loose[0], 80)}", "is not connected to the root (the joints form a loop)")
    return robot


__all__ = ["UrdfError", "UrdfRobot", "Link", "Joint", "Limit", "Inertial", "Shape", "parse_urdf", "rpy_matrix",
           "axis_angle", "joint_motion", "MAX_BYTES", "MOVING"]
