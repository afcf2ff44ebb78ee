"""The MJCF of a built model: the arm MuJoCo simulates when it hosts our controller.

Written from the flattened parameter vector, so it describes exactly the arm of a generated
model: a planar arm (:func:`mujoco_xml`) or a spatial chain (:func:`chain_mujoco_xml`). With
k_r = 1, rotor i turns rigidly with link i (ω_{i−1} + k_r q̇_i = ω_i) and sits on its joint axis,
so it folds into link i as a point mass with an inertia on that axis. No rigid-body engine
represents the gyroscopic coupling of a geared rotor (k_r ≠ 1: the terms k_ri I_mi off the
diagonal of B); an MJCF for k_r ≠ 1 is refused rather than silently wrong. The tests read this
MJCF as an independent engine's model (:mod:`ftsm_fast.testing.engines`).
"""

from __future__ import annotations

from dataclasses import dataclass
from xml.sax.saxutils import quoteattr

import numpy as np

from ftsm_fast.core.parameters import INERTIA_ENTRIES, LINK_FIELDS
from ftsm_fast.core.validation import SpecError


def rigid_links(m: int, names: tuple[str, ...], values) -> list[dict[str, float]]:
    """Each link of a planar arm as a rigid body's fields (refused unless k_r = 1)."""
    p = dict(zip(names, (float(v) for v in values), strict=True))
    links = []
    for i in range(1, m + 1):
        link = {f: p[f"{f}{i}"] for f in LINK_FIELDS}
        if link["k_r"] != 1.0:
            raise SpecError(
                f"params: k_r{i} = {link['k_r']!r}; rigid-body engines can only represent"
                " k_r = 1 (a geared rotor's gyroscopic coupling has no equivalent body)")
        links.append(link)
    return links


def mujoco_xml(m: int, names: tuple[str, ...], values, *, name: str = "arm",
               timestep: float = 1e-4, actuated: tuple[int, ...] | None = None,
               locked: dict[int, float] | None = None, damping: float = 0.0,
               plugin: Plugin | None = None) -> str:
    """MJCF of the planar arm: hinge joints about z, gravity along −y, no contacts.

    Bodies carry explicit inertials (no geoms), so MuJoCo infers nothing. ``actuated`` lists the
    0-based joints that get a torque motor (default: all). ``locked`` maps 0-based joints to a
    fixed angle: a locked brake, the joint replaced by a rigid rotation (MuJoCo then computes the
    brake's reaction itself). ``damping`` is the viscous friction f_d on every hinge.
    ``plugin``: the actuators are that MuJoCo plugin's (:class:`Plugin`), not motors.
    """
    p = dict(zip(names, values, strict=True))
    links = rigid_links(m, names, values)
    locked = {int(j): float(a) for j, a in (locked or {}).items()}
    damping = float(damping)
    actuated = tuple(i for i in range(m) if i not in locked) if actuated is None else actuated

    def body(i: int, indent: str) -> str:
        link = links[i]
        pos = f"{links[i - 1]['a']!r} 0 0" if i > 0 else "0 0 0"
        inner = body(i + 1, indent + "  ") if i + 1 < m else ""
        if i in locked:
            head = f'{indent}<body name="link{i + 1}" pos="{pos}" euler="0 0 {locked[i]!r}">\n'
        else:
            head = (f'{indent}<body name="link{i + 1}" pos="{pos}">\n'
                    f'{indent}  <joint name="joint{i + 1}" type="hinge" axis="0 0 1"'
                    f' damping="{damping!r}"/>\n')
        return (
            head
            + f'{indent}  <inertial pos="{link["l"]!r} 0 0" mass="{link["m_l"]!r}"'
            f' diaginertia="{link["I_l"]!r} {link["I_l"]!r} {link["I_l"]!r}"/>\n'
            f'{indent}  <body name="rotor{i + 1}" pos="0 0 0">\n'
            f'{indent}    <inertial pos="0 0 0" mass="{link["m_m"]!r}"'
            f' diaginertia="{link["I_m"]!r} {link["I_m"]!r} {link["I_m"]!r}"/>\n'
            f"{indent}  </body>\n{inner}"
            f"{indent}</body>\n"
        )

    return _mjcf(name, "", f"0 {-float(p['g0'])!r} 0", timestep, body(0, "    "), actuated,
                 plugin)


@dataclass(frozen=True)
class Plugin:
    """A MuJoCo actuator plugin driving the active joints: the instance ``controller`` of
    plugin ``name`` with its ``config`` (key → value text), and the keyframe ``start`` at
    ``qpos`` (None: no keyframe)."""

    name: str
    config: dict[str, str]
    qpos: tuple[float, ...] | None = None


def _mjcf(name: str, compiler: str, gravity: str, timestep: float, bodies: str,
          actuated, plugin: Plugin | None = None) -> str:
    """The MJCF document around a kinematic tree: RK4 at ``timestep``, no contacts, a torque
    motor u<i> on joint<i> for every 0-based joint in ``actuated`` (or, with ``plugin``, that
    plugin's actuator)."""
    extension = keyframe = ""
    if plugin is None:
        actuators = "".join(f'    <motor name="u{i + 1}" joint="joint{i + 1}" gear="1"/>\n'
                            for i in actuated)
    else:
        actuators = "".join(f'    <plugin name="u{i + 1}" joint="joint{i + 1}"'
                            f' plugin="{plugin.name}" instance="controller"/>\n'
                            for i in actuated)
        config = "".join(f"        <config key={quoteattr(k)} value={quoteattr(v)}/>\n"
                         for k, v in plugin.config.items())
        extension = (f'  <extension>\n    <plugin plugin="{plugin.name}">\n'
                     f'      <instance name="controller">\n{config}      </instance>\n'
                     "    </plugin>\n  </extension>\n")
        if plugin.qpos is not None:
            keyframe = (f'  <keyframe>\n    <key name="start" qpos="'
                        f'{" ".join(map(repr, map(float, plugin.qpos)))}"/>\n  </keyframe>\n')
    return (
        f'<mujoco model="{name}">\n'  # (model names are identifiers)
        f'  <compiler angle="radian"{compiler}/>\n'
        f'  <option gravity="{gravity}" timestep="{timestep!r}" integrator="RK4">\n'
        '    <flag contact="disable"/>\n'
        "  </option>\n"
        f"{extension}"
        "  <worldbody>\n"
        f"{bodies}"
        "  </worldbody>\n"
        f"  <actuator>\n{actuators}  </actuator>\n"
        f"{keyframe}"
        "</mujoco>\n"
    )


def _quat(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of a rotation matrix (Shepperd's method: the largest of
    w², x², y², z² is taken from the diagonal, the others from off-diagonal sums, so rotations
    by 180° come out right)."""
    R = np.asarray(R, float)
    t = np.trace(R)
    cases = [t, R[0, 0], R[1, 1], R[2, 2]]
    k = int(np.argmax(cases))
    if k == 0:
        w = np.sqrt(1.0 + t) / 2
        q = [w, (R[2, 1] - R[1, 2]) / (4 * w), (R[0, 2] - R[2, 0]) / (4 * w),
             (R[1, 0] - R[0, 1]) / (4 * w)]
    elif k == 1:
        x = np.sqrt(1.0 + 2 * R[0, 0] - t) / 2
        q = [(R[2, 1] - R[1, 2]) / (4 * x), x, (R[0, 1] + R[1, 0]) / (4 * x),
             (R[0, 2] + R[2, 0]) / (4 * x)]
    elif k == 2:
        y = np.sqrt(1.0 + 2 * R[1, 1] - t) / 2
        q = [(R[0, 2] - R[2, 0]) / (4 * y), (R[0, 1] + R[1, 0]) / (4 * y), y,
             (R[1, 2] + R[2, 1]) / (4 * y)]
    else:
        z = np.sqrt(1.0 + 2 * R[2, 2] - t) / 2
        q = [(R[1, 0] - R[0, 1]) / (4 * z), (R[0, 2] + R[2, 0]) / (4 * z),
             (R[1, 2] + R[2, 1]) / (4 * z), z]
    q = np.array(q)
    return q / np.linalg.norm(q)


def chain_mujoco_xml(manifest: dict, values, *, name: str | None = None,
                     timestep: float = 1e-4, locked: dict[int, float] | None = None,
                     damping: float = 0.0, plugin: Plugin | None = None) -> str:
    """MJCF of a spatial chain from its build manifest (geometry) and a parameter vector.

    Bodies are placed as the chain's joints (``rotation``, ``translation``), carry explicit full
    inertias (no geoms), hinge or slide joints along ``axis`` with the armature ``ia`` and the
    viscous friction ``damping``; gravity −g0 ẑ; every active joint gets a torque motor.
    ``locked`` maps 0-based joints to a fixed position: the joint is removed and its body fixed
    there (a locked brake; MuJoCo computes the reaction itself). ``plugin``: the actuators are
    that MuJoCo plugin's (:class:`Plugin`), not motors.
    """
    from ftsm_fast.core.parameters import BODY_FIELDS

    joints, m = manifest["joints"], int(manifest["m"])
    p = dict(zip(manifest["param_names"], (float(v) for v in values), strict=True))
    locked = {int(j): float(a) for j, a in (locked or {}).items()}
    active = set(manifest["active"])
    coupled = [n for n, v in p.items() if n[:2] == "rc" and n[2:].isdigit() and v != 0.0]
    if coupled:  # MuJoCo's joints have an armature, no rotor riding on the parent
        raise SpecError(f"params: MuJoCo has no rotor coupling (a motor's rotor carried by the"
                        f" previous body); {coupled[0]} = {p[coupled[0]]!r}: set it to 0 to"
                        " run this chain in MuJoCo")

    def body(i: int, indent: str) -> str:
        j = joints[i]
        b = {f: p[f"{f}{i + 1}"] for f in BODY_FIELDS}
        R, pos, axis = np.array(j["rotation"]), np.array(j["translation"]), np.array(j["axis"])
        if i in locked and j["kind"] == "revolute":
            k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
            R = R @ (np.eye(3) + np.sin(locked[i]) * k + (1 - np.cos(locked[i])) * k @ k)
        elif i in locked:
            pos = pos + R @ axis * locked[i]
        fmt = " ".join
        # (MJCF names are ours, link<i>/joint<i>: a URDF name may hold any character)
        head = (f'{indent}<body name="link{i + 1}" pos="{fmt(map(repr, pos.tolist()))}"'
                f' quat="{fmt(map(repr, _quat(R).tolist()))}">\n')
        if i not in locked:
            head += (f'{indent}  <joint name="joint{i + 1}" type="'
                     f'{"hinge" if j["kind"] == "revolute" else "slide"}"'
                     f' axis="{fmt(map(repr, axis.tolist()))}" armature="{b["ia"]!r}"'
                     f' damping="{float(damping)!r}" limited="false"/>\n')
        full = [b["ixx"], b["iyy"], b["izz"], b["ixy"], b["ixz"], b["iyz"]]
        tensor = np.array([[b["ixx"], b["ixy"], b["ixz"]], [b["ixy"], b["iyy"], b["iyz"]],
                           [b["ixz"], b["iyz"], b["izz"]]])
        if not (b["m"] > 0 and np.linalg.eigvalsh(tensor).min() > 0):
            raise SpecError(f"params: MuJoCo needs a positive mass and a positive definite"
                            f" inertia for every moving body; body {i + 1} (joint"
                            f" {j['name']!r}) has m{i + 1} = {b['m']!r} and inertia eigenvalues"
                            f" {np.linalg.eigvalsh(tensor).round(12).tolist()}")
        inner = body(i + 1, indent + "  ") if i + 1 < m else ""
        return (head + f'{indent}  <inertial pos="{b["cx"]!r} {b["cy"]!r} {b["cz"]!r}"'
                f' mass="{b["m"]!r}" fullinertia="{fmt(map(repr, full))}"/>\n'
                f"{inner}{indent}</body>\n")

    return _mjcf(name or manifest["model"], ' balanceinertia="false"', f"0 0 {-p['g0']!r}",
                 timestep, body(0, "    "),
                 [i for i in range(m) if i in active and i not in locked], plugin)


#: MuJoCo's smallest admissible mass and principal moment (its mjMINVAL is 1e-15; a margin).
MUJOCO_MIN = 1e-12


def _holdable(mass: float, inertia: np.ndarray) -> bool:
    """Can MuJoCo hold this body: mass and principal moments above MUJOCO_MIN, and the triangle
    inequality (its compiler refuses "inertia must satisfy A + B >= C")?"""
    a, b, c = np.linalg.eigvalsh(inertia)
    return mass > MUJOCO_MIN and a > MUJOCO_MIN and a + b >= c * (1.0 + 1e-9)


def mujoco_holdable(manifest: dict, values) -> tuple[np.ndarray, list[dict]]:
    """The parameter vector of a chain with every moving body made one MuJoCo can hold, and
    what changed (a list of {body, joint, exact, change}; empty when nothing did).

    MuJoCo needs every moving body to have a positive mass and an inertia that a rigid body
    has; published models do not always give one (the PUMA 560's link 1 has mass 0 and only
    its moment about the joint axis; its link 3 breaks the triangle inequality). The first
    body, turning about a fixed revolute axis a, shows only its moment about a: it gets a
    tiny mass on that axis and λ(I − a aᵀ) added to its inertia, which changes no term of the
    dynamics (exact). Any other body gets the nearest inertia MuJoCo holds (its smallest
    principal moment raised until the triangle inequality holds) and a tiny mass: that
    changes the arm (``exact`` False); the caller simulates the changed arm in both engines
    and reports it.
    """
    names = list(manifest["param_names"])
    out = np.array(values, dtype=float)
    at = {n: k for k, n in enumerate(names)}
    masses = [out[at[f"m{i + 1}"]] for i in range(int(manifest["m"]))]
    tiny_mass = 1e-9 * max(max(masses), 1.0)
    changes = []
    for i, joint in enumerate(manifest["joints"]):
        k = str(i + 1)
        mass, com = out[at["m" + k]], np.array([out[at[f"c{x}{k}"]] for x in "xyz"])
        inertia = np.zeros((3, 3))
        for (r, s), key in INERTIA_ENTRIES.items():
            inertia[r, s] = inertia[s, r] = out[at[key + k]]
        if _holdable(mass, inertia):
            continue
        exact = i == 0 and joint["kind"] == "revolute"
        said = []
        if mass <= MUJOCO_MIN:
            mass = tiny_mass
            said.append(f"mass 0 → {mass:.3g} kg" + (" on the joint axis" if exact else ""))
            if exact:
                axis = np.array(joint["axis"], float)
                com = (com @ axis) * axis
        scale = max(float(np.abs(np.linalg.eigvalsh(inertia)).max()), 1e-6)
        if not _holdable(mass, inertia):
            if exact:  # λ (I − a aᵀ): nothing about the axis, the only moment body 1 shows
                axis = np.array(joint["axis"], float)
                perpendicular = np.eye(3) - np.outer(axis, axis)
                lam = scale * 1e-9
                while not _holdable(mass, inertia + lam * perpendicular):
                    lam *= 2.0
                inertia = inertia + lam * perpendicular
                said.append(f"inertia + {lam:.3g} (I − a aᵀ) kg m² (none about the axis a)")
            else:  # the nearest inertia with moments a' + b >= c and a' > 0
                w, V = np.linalg.eigh(inertia)
                w_new = w.copy()
                w_new[0] = max(w[0], w[2] - w[1], scale * 1e-9) * (1.0 + 1e-6)
                inertia = (V * w_new) @ V.T
                said.append(f"smallest principal moment {w[0]:.4g} → {w_new[0]:.4g} kg m²"
                            " (a rigid body's moments satisfy the triangle inequality)")
        out[at["m" + k]] = mass
        for x, v in zip("xyz", com, strict=True):
            out[at[f"c{x}{k}"]] = v
        for (r, s), key in INERTIA_ENTRIES.items():
            out[at[key + k]] = inertia[r, s]
        changes.append({"body": i + 1, "joint": joint["name"], "exact": exact,
                        "change": "; ".join(said)})
    return out, changes
