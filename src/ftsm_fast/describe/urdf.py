"""URDF (and a robot TOML around one) → a validated :class:`~ftsm_fast.describe.chain.ChainSpec`.

Our own reader (the standard library's XML parser and NumPy), so the dynamics it leads to can be
checked against engines that parse the same file with their own code (Pinocchio's urdfdom,
MuJoCo's importer). What it reads: links' ``<inertial>`` (mass, origin xyz/rpy, full inertia
tensor), joints' type, parent, child, origin, axis, ``<limit>``, ``<dynamics>`` and ``<mimic>``;
geometry and meshes are never opened.

* The chain runs from the root link to a tip link: ``tip`` names it; without it the movable joints
  must lie on one root → leaf path (a tree with movable joints on two branches is refused with
  its leaf links).
* Fixed joints, and movable joints off the chain (a gripper's fingers; held at q = 0), merge their
  child's inertia into the chain body that carries them; everything fixed to the root is the
  immobile base and drops out.
* Floating, planar and mimic joints on the chain and closed loops are refused, naming the joint.
* Rotation entries within 1e-12 of 0 or ±1 are snapped to them (cos(π/2) rounds to 6e-17), so the
  generated code folds structural zeros and unit axes; the model changes by at most that.
"""

from __future__ import annotations

import math
import re
import xml.etree.ElementTree as ET
from dataclasses import replace
from pathlib import Path

import numpy as np

from ftsm_fast.core.parameters import COULOMB_LAWS
from ftsm_fast.core.validation import MAX_MAGNITUDE, SpecError, check_table, field_number
from ftsm_fast.describe.chain import (
    Body,
    ChainSpec,
    JointSpec,
    as_tuples,
    joint_names,
    joint_overrides,
    physical_inertia,
    snap,
    with_roles,
)
from ftsm_fast.describe.spec import MAX_LINKS, NAME_PATTERN, check_model_name

#: URDF joint types and what they become on the chain.
MOVABLE = {"revolute": "revolute", "continuous": "revolute", "prismatic": "prismatic"}
REFUSED = ("floating", "planar")
#: The robot-TOML fields of a URDF-based description.
TOML_FIELDS = ("name", "urdf", "tip", "passive", "brake", "g0", "f_s", "f_d", "joint",
               "coulomb_law")
JOINT_FIELDS = ("armature", "I_m", "k_r", "effort", "damping", "friction", "mass", "com",
                "inertia", "rotor_coupling")
#: A URDF number: a plain ASCII decimal, as urdfdom reads it (no digit separators, no other
#: scripts' digits, no inf or nan).
DECIMAL = re.compile(r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")


def _decimal(where: str, text: str | None, bound: float = MAX_MAGNITUDE) -> float:
    """One URDF number (see :data:`DECIMAL`), finite, of magnitude at most ``bound``."""
    if text is None:
        raise SpecError(f"{where} is missing (the URDF requires it)")
    if not DECIMAL.fullmatch(text.strip()):
        raise SpecError(f"{where} must be a plain decimal number, got {text!r}")
    x = float(text)
    if not math.isfinite(x) or abs(x) > bound:
        raise SpecError(f"{where} = {text.strip()} must be finite with magnitude <= {bound:g}")
    return x


def _floats(where: str, text: str | None, n: int, default: tuple[float, ...],
            bound: float = MAX_MAGNITUDE) -> np.ndarray:
    """``n`` numbers separated by white space (``default`` when the attribute is absent)."""
    if text is None:
        return np.array(default, float)
    parts = text.split()
    if len(parts) != n:
        raise SpecError(f"{where} must be {n} finite numbers, got {text!r}")
    return np.array([_decimal(f"{where} entry {k + 1}", p, bound) for k, p in enumerate(parts)])


def unit_axis(where: str, axis: np.ndarray) -> np.ndarray:
    """``axis`` scaled to length 1 without overflow or underflow (divided by its largest
    component first: the norm of (1e200, 0, 0) is inf, of (1e-200, 0, 0) is 0), or a SpecError
    for a zero axis."""
    largest = float(np.abs(axis).max())
    if largest == 0.0:
        raise SpecError(f"{where} is zero")
    scaled = axis / largest
    return scaled / float(np.linalg.norm(scaled))


def rpy_matrix(rpy: np.ndarray) -> np.ndarray:
    """URDF's fixed-axis roll-pitch-yaw: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    (cr, cp, cy), (sr, sp_, sy) = np.cos(rpy), np.sin(rpy)
    return np.array([[cy * cp, cy * sp_ * sr - sy * cr, cy * sp_ * cr + sy * sr],
                     [sy * cp, sy * sp_ * sr + cy * cr, sy * sp_ * cr - cy * sr],
                     [-sp_, cp * sr, cp * cr]])


def _origin(where: str, element) -> tuple[np.ndarray, np.ndarray]:
    """(rotation, translation) of an ``<origin>`` child (identity when absent)."""
    node = element.find("origin")
    if node is None:
        return np.eye(3), np.zeros(3)
    xyz = _floats(f"{where} <origin xyz>", node.get("xyz"), 3, (0.0, 0.0, 0.0))
    rpy = _floats(f"{where} <origin rpy>", node.get("rpy"), 3, (0.0, 0.0, 0.0))
    return snap(rpy_matrix(rpy)), xyz


def _inertial(where: str, link) -> Body:
    node = link.find("inertial")
    if node is None:
        return Body.zero()
    mass_node, inertia_node = node.find("mass"), node.find("inertia")
    if mass_node is None or inertia_node is None:
        raise SpecError(f"{where}: <inertial> needs <mass> and <inertia>")
    mass = field_number(where, "inertial/mass", _decimal(f"{where}: <mass value>",
                                                         mass_node.get("value")),
                        kind="nonnegative")
    names = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
    v = {k: _decimal(f"{where}: <inertia {k}>", inertia_node.get(k)) for k in names}
    inertia = np.array([[v["ixx"], v["ixy"], v["ixz"]], [v["ixy"], v["iyy"], v["iyz"]],
                        [v["ixz"], v["iyz"], v["izz"]]])
    R, p = _origin(f"{where} <inertial>", node)
    return Body(mass, tuple(p), tuple(map(tuple, R @ inertia @ R.T)))


def _physical(where: str, body: Body) -> None:
    """A moving link's inertia must be finite with principal moments ≥ 0; one that breaks the
    triangle inequality is kept with a warning
    (:func:`ftsm_fast.describe.chain.physical_inertia`)."""
    physical_inertia(where, "<inertia>", np.asarray(body.inertia, float))


def _read_tree(path: Path):
    try:
        root = ET.parse(path).getroot()
    except OSError as exc:
        raise SpecError(f"{path}: cannot read ({exc.strerror})") from None
    except (ET.ParseError, LookupError, ValueError) as exc:  # (LookupError: unknown encoding)
        raise SpecError(f"{path}: not valid XML ({exc})") from None
    except RecursionError:
        raise SpecError(f"{path}: not a robot description (nested too deeply)") from None
    if root.tag != "robot":
        raise SpecError(f"{path}: the root element is <{root.tag}>, not <robot>")
    return root


def load_urdf(path: str | Path, *, name: str | None = None, tip: str | None = None,
              source: str | None = None) -> ChainSpec:
    """Read a URDF into a chain with every joint active (see the module docstring).

    ``name`` defaults to the file's stem (made a valid model name); ``source`` is what errors and
    the spec call the description (default: the path).
    """
    path = Path(path)
    where = source or str(path)
    root = _read_tree(path)
    links = {}
    for link in root.findall("link"):
        lname = link.get("name")
        if not lname:
            raise SpecError(f"{path}: a <link> has no name")
        if lname in links:
            raise SpecError(f"{path}: link '{lname}' is defined twice")
        links[lname] = _inertial(f"{path}: link '{lname}'", link)
    if "world" not in links and any(p.get("link") == "world" for p in root.iter("parent")):
        # Gazebo's convention: a parent link 'world' need not be defined (the fixed frame)
        import xml.etree.ElementTree as ET

        links["world"] = _inertial(f"{path}: link 'world'", ET.Element("link", name="world"))
    joints, parent_of = {}, {}
    for joint in root.findall("joint"):
        jname = joint.get("name")
        jw = f"{path}: joint '{jname}'"
        if not jname or jname in joints:
            raise SpecError(f"{path}: a <joint> has no name or a repeated one ({jname!r})")
        parent, child = joint.find("parent"), joint.find("child")
        if parent is None or child is None:
            raise SpecError(f"{jw}: needs <parent link> and <child link>")
        p, c = parent.get("link"), child.get("link")
        for role, lk in (("parent", p), ("child", c)):
            if lk not in links:
                raise SpecError(f"{jw}: {role} link {lk!r} is not defined")
        if c in parent_of:
            raise SpecError(f"{jw}: link '{c}' already has parent joint '{parent_of[c]}'"
                            " (a closed loop; only trees are supported)")
        parent_of[c] = jname
        joints[jname] = joint
    roots = [lk for lk in links if lk not in parent_of]
    if not links:
        raise SpecError(f"{path}: the <robot> has no <link> (an unexpanded xacro stub?)")
    if len(roots) != 1:
        raise SpecError(f"{path}: expected one root link, found {len(roots)}: {roots[:10]}")
    base = roots[0]
    children: dict[str, list[str]] = {lk: [] for lk in links}
    for jname, joint in joints.items():
        children[joint.find("parent").get("link")].append(jname)
    reached, todo = {base}, [base]
    while todo:  # every link must hang from the root: anything else sits on a closed loop
        for jname in children[todo.pop()]:
            child_link = joints[jname].find("child").get("link")
            if child_link not in reached:
                reached.add(child_link)
                todo.append(child_link)
    if len(reached) != len(links):
        loop = sorted(parent_of[lk] for lk in links if lk not in reached)
        raise SpecError(f"{path}: joints {loop} form a closed loop not connected to the root"
                        f" '{base}' (only trees are supported)")

    def child(jname: str) -> str:
        return joints[jname].find("child").get("link")

    def movable(jname: str) -> bool:
        return joints[jname].get("type") != "fixed"

    def path_to(link: str) -> list[str]:
        out = []
        while link != base:
            out.append(parent_of[link])
            link = joints[parent_of[link]].find("parent").get("link")
        return out[::-1]

    if tip is not None:
        if tip not in links:
            raise SpecError(f"{where}: tip link {tip!r} is not in the URDF")
        route = path_to(tip)
    else:
        leaves = [lk for lk in links if not children[lk]]
        routes = [path_to(lk) for lk in leaves]
        moving = [[j for j in r if movable(j)] for r in routes]
        longest = max(moving, key=len)
        if any(mv[: len(longest)] != longest[: len(mv)] for mv in moving):
            branched = sorted(lk for lk, mv in zip(leaves, moving, strict=True) if mv)
            raise SpecError(f"{where}: the URDF is a tree with movable joints on more than one"
                            f" branch; pick the chain with --tip (or 'tip =') one of the leaf"
                            f" links {branched}")
        route = path_to(child(longest[-1])) if longest else []
    chain = [j for j in route if movable(j)]
    if not chain:
        raise SpecError(f"{where}: no movable joint between the root '{base}' and the tip")
    if len(chain) > MAX_LINKS:
        raise SpecError(f"{where}: the chain has {len(chain)} joints; at most {MAX_LINKS}")
    for jname in chain:
        kind = joints[jname].get("type")
        if kind in REFUSED or kind not in MOVABLE:
            raise SpecError(f"{path}: joint '{jname}' has type {kind!r}; a chain joint must be"
                            f" revolute, continuous or prismatic")
        if joints[jname].find("mimic") is not None:
            raise SpecError(f"{path}: joint '{jname}' mimics another joint; mimic joints on the"
                            " chain are not supported")
    on_chain = set(chain)

    # Lump every link into the chain body that carries it (pose at q = 0 of off-chain joints).
    lumped = {jname: Body.zero() for jname in chain}
    frames = {}  # link → (carrier joint or None for the base, R, p) relative to the carrier frame

    todo = [(base, None, np.eye(3), np.zeros(3))]  # depth first, without recursion
    while todo:
        link, carrier, R, p = todo.pop()
        frames[link] = (carrier, R, p)
        if carrier is not None:  # (links fixed to the base drop out, whatever they hold)
            _physical(f"{path}: link '{link}'", links[link])
            # (every number is bounded: the sum is finite, and ChainSpec bounds its parameters)
            lumped[carrier] = lumped[carrier] + links[link].moved(R, p)
        for jname in children[link]:
            Rj, pj = _origin(f"{path}: joint '{jname}'", joints[jname])
            if jname in on_chain:
                todo.append((child(jname), jname, np.eye(3), np.zeros(3)))
            else:
                todo.append((child(jname), carrier, R @ Rj, R @ pj + p))
    out = []
    for jname in chain:
        joint = joints[jname]
        jw = f"{path}: joint '{jname}'"
        parent_link = joint.find("parent").get("link")
        _, Rp, pp = frames[parent_link]
        Rj, pj = _origin(jw, joint)
        axis_node = joint.find("axis")
        # a direction: any finite scale is valid (URDF normalises it)
        axis = _floats(f"{jw} <axis xyz>", None if axis_node is None else axis_node.get("xyz"),
                       3, (1.0, 0.0, 0.0), bound=math.inf)
        axis = unit_axis(f"{jw}: <axis xyz>", axis)
        limit = joint.find("limit")
        effort = math.inf
        if limit is not None and limit.get("effort") is not None:
            effort = field_number(jw, "limit effort", _decimal(f"{jw}: <limit effort>",
                                                               limit.get("effort")),
                                  kind="nonnegative") or math.inf  # effort="0": unset in URDFs
        velocity = math.inf
        if limit is not None and limit.get("velocity") is not None:
            velocity = field_number(jw, "limit velocity", _decimal(
                f"{jw}: <limit velocity>", limit.get("velocity")),
                kind="nonnegative") or math.inf  # velocity="0": unset, as effort
        bounds = {}
        if limit is not None and joint.get("type") != "continuous":
            for f in ("lower", "upper"):
                if limit.get(f) is not None:
                    bounds[f] = field_number(jw, f"limit {f}", _decimal(
                        f"{jw}: <limit {f}>", limit.get(f)), kind="real")
            if bounds.get("lower", -math.inf) > bounds.get("upper", math.inf):
                raise SpecError(f"{jw}: <limit lower> {bounds['lower']:g} is above <limit upper>"
                                f" {bounds['upper']:g}")
        dynamics = joint.find("dynamics")
        friction = {f: 0.0 if dynamics is None or dynamics.get(f) is None else field_number(
            jw, f"dynamics {f}", _decimal(f"{jw}: <dynamics {f}>", dynamics.get(f)),
            kind="nonnegative") for f in ("damping", "friction")}
        out.append(JointSpec(
            name=jname, kind=MOVABLE[joint.get("type")],
            rotation=as_tuples(snap(Rp @ Rj)), translation=as_tuples(Rp @ pj + pp),
            axis=as_tuples(snap(axis)), body=lumped[jname], effort=effort,
            velocity=velocity, continuous=joint.get("type") == "continuous", **friction, **bounds))
    model_name = name if name is not None else _stem_name(path)
    check_model_name(model_name, where if name is None or source else f"{where} (--name)")
    # ROS's <transmission> blocks say which joints a motor drives: where a URDF has any, a joint
    # of the chain without one is passive (the lab's pendubot.urdf drives Joint1 alone)
    driven = {j.get("name") for t in root.findall("transmission") for j in t.findall("joint")}
    note = ""
    if driven:
        if not driven & {j.name for j in out}:
            raise SpecError(f"{where}: its <transmission> blocks drive none of the chain's joints"
                            f" ({', '.join(j.name for j in out)}): a robot needs an actuator")
        out = [replace(j, passive=j.name not in driven) for j in out]
        if any(j.passive for j in out):
            note = "the URDF's <transmission> blocks"
    return ChainSpec(name=model_name, source=where, joints=tuple(out), g0=9.81,
                     passive_source=note)


def _stem_name(path: Path) -> str:
    """A model name from a file stem: lower case, other characters as single underscores."""
    text = "".join(ch if ch.isalnum() and ch.isascii() else "_" for ch in path.stem.lower())
    text = "_".join(part for part in text.split("_") if part)
    return text if text[:1].isalpha() else f"robot_{text}"


def chain_from_toml(data: dict, path: Path) -> ChainSpec:
    """A robot TOML around a URDF (``urdf = "file.urdf"``, relative to the TOML): name, tip,
    passive and braked joints by name, g0/f_s/f_d, and per-joint ``[joint.<name>]`` rotor data
    (``armature``, or ``I_m`` and ``k_r``: armature = k_r² I_m), ``effort`` (N m or N),
    friction and the body's inertia (:func:`~ftsm_fast.describe.chain.joint_overrides`), and
    ``coulomb_law``, the shape of every joint's Coulomb friction (default ``"tanh"``)."""
    source = str(path)
    for key in data:
        if key not in TOML_FIELDS:
            raise SpecError(f"{source}: unknown field '{key}' (known: {', '.join(TOML_FIELDS)})")
    urdf = data.get("urdf")
    if not isinstance(urdf, str) or not urdf:
        raise SpecError(f"{source}: field 'urdf' must name a URDF file, got {urdf!r}")
    urdf_path = (path.parent / urdf).resolve()
    if not urdf_path.is_file():
        raise SpecError(f"{source}: field 'urdf' = {urdf!r}: no file {urdf_path}")
    tip = data.get("tip")
    if tip is not None and not isinstance(tip, str):
        raise SpecError(f"{source}: field 'tip' must be a link name, got {tip!r}")
    name = data.get("name", path.stem)
    if "name" not in data and not NAME_PATTERN.fullmatch(name):
        raise SpecError(f"{source}: no field 'name', and the file's stem {name!r} is not a model"
                        " name (lower-case letters, digits, single underscores): add name = ...")
    check_model_name(name, source)
    chain = load_urdf(urdf_path, name=name, tip=tip, source=f"{source} (urdf {urdf})")
    rotor = data.get("joint", {})
    if not isinstance(rotor, dict):
        raise SpecError(f"{source}: field 'joint' must be tables [joint.<name>], got {rotor!r}")
    joint_names(source, "joint", list(rotor), chain)
    joints = []
    for j in chain.joints:
        extra = rotor.get(j.name, {})
        where = f"{source}: [joint.{j.name}]"
        check_table(where, extra, JOINT_FIELDS)
        joints.append(joint_overrides(where, extra, j))
    law = data.get("coulomb_law", "tanh")
    if law not in COULOMB_LAWS:
        raise SpecError(f"{source}: field 'coulomb_law' must be one of {', '.join(COULOMB_LAWS)},"
                        f" got {law!r}")
    return with_roles(replace(chain, source=source, files=(str(urdf_path),),
                              joints=tuple(joints), coulomb_law=law), data)
