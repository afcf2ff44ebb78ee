"""A bad URDF or robot TOML is refused with a message naming the file, the element or field and
the value; a tree needs --tip; what a chain cannot hold is refused by the joint's name."""

from __future__ import annotations

import pytest

from ftsm_fast.core.validation import SpecError
from ftsm_fast.describe.descriptions import load_spec

LINK = '<link name="{name}"><inertial><mass value="1"/><inertia ixx="0.1" ixy="0" ixz="0"' \
       ' iyy="0.1" iyz="0" izz="0.1"/></inertial></link>'


def joint(name, parent, child, kind="revolute", extra=""):
    return (f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
            f'<origin xyz="0 0 0.5"/><axis xyz="0 1 0"/>{extra}</joint>')


def urdf(tmp_path, body: str, name: str = "robot.urdf"):
    path = tmp_path / name
    path.write_text(f'<?xml version="1.0"?><robot name="r">{body}</robot>')
    return path


def links(*names):
    return "".join(LINK.format(name=n) for n in names)


def test_a_two_link_chain_is_read_with_every_joint_active(tmp_path):
    spec = load_spec(urdf(tmp_path, links("base", "a", "b") + joint("j1", "base", "a")
                          + joint("j2", "a", "b", "prismatic")))
    assert [j.name for j in spec.joints] == ["j1", "j2"] and spec.active == (0, 1)
    assert [j.kind for j in spec.joints] == ["revolute", "prismatic"] and spec.name == "robot"


def test_a_tree_without_tip_lists_its_leaves_and_a_tip_picks_the_chain(tmp_path):
    body = (links("base", "a", "left", "right") + joint("j1", "base", "a")
            + joint("jl", "a", "left", "prismatic") + joint("jr", "a", "right", "prismatic"))
    path = urdf(tmp_path, body)
    with pytest.raises(SpecError, match=r"robot.urdf.*--tip.*\['left', 'right'\]"):
        load_spec(path)
    spec = load_spec(path, tip="left")
    assert [j.name for j in spec.joints] == ["j1", "jl"]
    assert spec.joints[0].body.mass == 2.0  # link a and the off-chain finger "right", lumped
    with pytest.raises(SpecError, match="tip link 'nowhere' is not in the URDF"):
        load_spec(path, tip="nowhere")


@pytest.mark.parametrize("kind", ["floating", "planar"])
def test_floating_and_planar_joints_on_the_chain_are_refused_by_name(tmp_path, kind):
    path = urdf(tmp_path, links("base", "a") + joint("free_joint", "base", "a", kind))
    with pytest.raises(SpecError, match=f"joint 'free_joint' has type '{kind}'"):
        load_spec(path)


def test_a_mimic_joint_on_the_chain_is_refused_by_name(tmp_path):
    path = urdf(tmp_path, links("base", "a", "b") + joint("j1", "base", "a")
                + joint("j2", "a", "b", extra='<mimic joint="j1"/>'))
    with pytest.raises(SpecError, match="joint 'j2' mimics another joint"):
        load_spec(path)


def test_a_closed_loop_is_refused_naming_the_joint(tmp_path):
    path = urdf(tmp_path, links("base", "a", "b") + joint("j1", "base", "a")
                + joint("j2", "a", "b") + joint("j3", "base", "b"))
    with pytest.raises(SpecError, match="joint 'j3': link 'b' already has parent joint 'j2'"):
        load_spec(path)


@pytest.mark.parametrize("body, message", [
    (links("base", "a") + joint("j1", "base", "ghost"), "child link 'ghost' is not defined"),
    (links("base", "a").replace('value="1"', 'value="heavy"') + joint("j1", "base", "a"),
     "<mass value> must be a plain decimal number, got 'heavy'"),
    (links("base", "a").replace('value="1"', 'value="-1"', 2) + joint("j1", "base", "a"),
     "inertial/mass' must be >= 0"),
    (links("base", "a") + joint("j1", "base", "a").replace('xyz="0 0 0.5"', 'xyz="0 0"'),
     r"joint 'j1' <origin xyz> must be 3 finite numbers, got '0 0'"),
    (links("base", "a") + joint("j1", "base", "a").replace('<axis xyz="0 1 0"/>',
                                                           '<axis xyz="0 0 0"/>'),
     "joint 'j1': <axis xyz> is zero"),
    (links("base") + LINK.format(name="a").replace('ixy="0"', 'ixy="5"')
     + joint("j1", "base", "a"), "link 'a': <inertia> is not positive semidefinite"),
    (links("base", "a") + joint("j1", "base", "a", "fixed"),
     "no movable joint between the root 'base' and the tip"),
    (links("base", "a"), r"expected one root link, found 2: \['base', 'a'\]"),
    ("", "has no <link>"),
])
def test_bad_elements_are_named(tmp_path, body, message):
    with pytest.raises(SpecError, match=message):
        load_spec(urdf(tmp_path, body))


def test_not_xml_is_a_clear_error(tmp_path):
    path = tmp_path / "broken.urdf"
    path.write_text("<robot><link></robot>")
    with pytest.raises(SpecError, match="broken.urdf: not valid XML"):
        load_spec(path)


def _toml(tmp_path, text: str):
    urdf(tmp_path, links("base", "a", "b") + joint("j1", "base", "a") + joint("j2", "a", "b"),
         "two.urdf")
    path = tmp_path / "robot.toml"
    path.write_text('name = "two"\nurdf = "two.urdf"\n' + text)
    return path


def test_a_robot_toml_sets_passive_brake_and_rotor_data_by_joint_name(tmp_path):
    spec = load_spec(_toml(tmp_path, 'passive = ["j2"]\nbrake = ["j2"]\ng0 = 9.8\n'
                                     '[joint.j1]\nI_m = 0.001\nk_r = 100\neffort = 50\n'))
    assert spec.active == (0,) and spec.passive == (1,) and spec.brakes == (False, True)
    assert spec.joints[0].armature == pytest.approx(10.0) and spec.joints[0].effort == 50
    assert spec.g0 == 9.8 and spec.param_names[10] == "ia1"


@pytest.mark.parametrize("text, message", [
    ('passive = ["j9"]\n', r"field 'passive': 'j9' is not a joint of the chain \(joints: j1, j2\)"),
    ('brake = ["j2"]\n', "field 'brake': joint 'j2' is not passive"),
    ('passive = ["j1", "j2"]\n', "every joint is passive"),
    ('[joint.j1]\narmature = 0.1\nI_m = 0.1\nk_r = 2\n', "give 'armature' or 'I_m' and 'k_r'"),
    ('[joint.j1]\nk_r = 2\n', "'I_m' and 'k_r' come together"),
    ('[joint.j1]\nspeed = 2\n', r"\[joint.j1\]: unknown field 'speed'"),
    ('[joint.j1]\narmature = -1\n', "field 'armature' must be >= 0"),
    ('colour = "red"\n', "unknown field 'colour'"),
])
def test_robot_toml_errors_name_file_field_and_value(tmp_path, text, message):
    with pytest.raises(SpecError, match=message):
        load_spec(_toml(tmp_path, text))


def test_a_robot_toml_naming_a_missing_urdf_says_which(tmp_path):
    path = tmp_path / "robot.toml"
    path.write_text('urdf = "absent.urdf"\n')
    with pytest.raises(SpecError, match=r"robot.toml: field 'urdf' = 'absent.urdf': no file"):
        load_spec(path)


def test_a_loop_of_joints_off_the_root_is_refused_with_or_without_tip(tmp_path):
    body = (links("base", "l1", "a", "b") + joint("j0", "base", "l1") + joint("j1", "a", "b")
            + joint("j2", "b", "a"))
    path = urdf(tmp_path, body)
    for tip in (None, "a"):
        with pytest.raises(SpecError, match=r"joints \['j1', 'j2'\] form a closed loop"):
            load_spec(path, tip=tip)
    selfish = urdf(tmp_path, links("base", "l1", "l2") + joint("j0", "base", "l1")
                   + joint("j2", "l2", "l2"), "self.urdf")
    with pytest.raises(SpecError, match=r"joints \['j2'\] form a closed loop"):
        load_spec(selfish, tip="l2")


def test_an_unknown_xml_encoding_is_a_clear_error(tmp_path):
    path = tmp_path / "robot.urdf"
    path.write_text('<?xml version="1.0" encoding="klingon"?><robot name="r"></robot>')
    with pytest.raises(SpecError, match="robot.urdf: not valid XML"):
        load_spec(path)


def test_thousands_of_fixed_links_are_lumped_without_recursion(tmp_path):
    names = [f"f{k}" for k in range(3000)]
    body = links("base", "a", *names) + joint("j1", "base", "a") + "".join(
        joint(f"x{k}", "a" if k == 0 else names[k - 1], names[k], "fixed") for k in range(3000))
    spec = load_spec(urdf(tmp_path, body))
    assert spec.m == 1 and spec.joints[0].body.mass == pytest.approx(3001.0)


def test_a_number_beyond_the_magnitude_bound_is_refused_by_element(tmp_path):
    far = LINK.format(name="b").replace("<mass", '<origin xyz="1e300 0 0"/><mass')
    path = urdf(tmp_path, links("base", "a") + far + joint("j1", "base", "a")
                + joint("x", "a", "b", "fixed"))
    with pytest.raises(SpecError, match=r"link 'b' <inertial> <origin xyz> entry 1 = 1e300 must"
                                        r" be finite with magnitude <= 1e\+09"):
        load_spec(path)


def test_an_inertia_too_large_once_lumped_is_refused_by_joint_and_parameter(tmp_path):
    # each number is within the bound, but 1e6 kg lumped into joint j1's body 1e5 m away give
    # it an inertia about its centre of mass of m1 m2 d² / (m1 + m2) = 1e10 kg m²: refused by
    # joint and parameter, not built into a robot of huge numbers
    far = LINK.format(name="b").replace('value="1"', 'value="1e6"').replace(
        "<mass", '<origin xyz="1e5 0 0"/><mass')
    path = urdf(tmp_path, links("base", "a") + far + joint("j1", "base", "a")
                + joint("x", "a", "b", "fixed"))
    with pytest.raises(SpecError, match=r"joint 'j1': parameter i[xyz]{2}1 = 1e\+10, derived"):
        load_spec(path)


def test_an_inertia_breaking_the_triangle_inequality_is_kept_with_a_warning(tmp_path):
    from ftsm_fast.describe.chain import InertiaWarning

    odd = LINK.format(name="a").replace('izz="0.1"', 'izz="5"')
    path = urdf(tmp_path, links("base") + odd + joint("j1", "base", "a"))
    with pytest.warns(InertiaWarning, match="link 'a'.*triangle inequality"):
        spec = load_spec(path)
    assert spec.joints[0].body.inertia[2][2] == 5.0


def test_a_chain_whose_mass_matrix_is_singular_is_refused_at_build(tmp_path):
    """A joint that moves no mass or inertia (a massless last link) would fault at run time:
    the build refuses it, naming the joint."""
    from codegen.build import build

    massless = '<link name="b"/>'
    path = urdf(tmp_path, links("base", "a") + massless + joint("j1", "base", "a")
                + joint("j2", "a", "b"))
    with pytest.raises(SpecError, match=r"mass matrix B is singular.*joints \['j2'\]"):
        build(path, tmp_path / "out")
    assert not (tmp_path / "out" / "robot").exists()


@pytest.mark.parametrize("axis", ["1e200 0 0", "1e-200 0 0", "3e307 0 0", "7 0 0"])
def test_an_axis_of_any_finite_scale_is_normalised_without_overflow(tmp_path, axis):
    body = links("base", "a") + joint("j1", "base", "a").replace('<axis xyz="0 1 0"/>',
                                                                f'<axis xyz="{axis}"/>')
    assert load_spec(urdf(tmp_path, body)).joints[0].axis == (1.0, 0.0, 0.0)


def test_a_huge_axis_in_a_robot_toml_builds_the_robot_of_the_unit_axis(tmp_path):
    """The axis (1e200, 0, 0) once became (0, 0, 0): with an armature the robot built, with its
    link's inertia missing from B. Now it is the robot of the axis (1, 0, 0), number for
    number."""
    specs = []
    for k, axis in enumerate(("1e200 0 0", "1 0 0")):
        folder = tmp_path / str(k)
        folder.mkdir()
        urdf(folder, links("base", "a") + joint("j1", "base", "a").replace(
            '<axis xyz="0 1 0"/>', f'<axis xyz="{axis}"/>'))
        (folder / "robot.toml").write_text('name = "r"\nurdf = "robot.urdf"\n'
                                           '[joint.j1]\narmature = 0.5\n')
        specs.append(load_spec(folder / "robot.toml"))
    assert specs[0].param_values == specs[1].param_values
    assert specs[0].joints[0].axis == specs[1].joints[0].axis == (1.0, 0.0, 0.0)


@pytest.mark.parametrize("value, words", [
    ("1_000", "must be a plain decimal number, got '1_000'"),
    ("\u0661\u0662", "must be a plain decimal number"),  # Arabic-Indic digits 12
    ("inf", "must be a plain decimal number, got 'inf'"),
    ("nan", "must be a plain decimal number, got 'nan'"),
    ("0x10", "must be a plain decimal number, got '0x10'"),
])
def test_urdf_numbers_are_plain_ascii_decimals(tmp_path, value, words):
    body = links("base") + LINK.format(name="a").replace('value="1"', f'value="{value}"') \
        + joint("j1", "base", "a")
    with pytest.raises(SpecError, match=f"link 'a': <mass value> {words}"):
        load_spec(urdf(tmp_path, body))


@pytest.mark.parametrize("attribute", ["ixx", "ixy", "ixz", "iyy", "iyz", "izz"])
def test_every_inertia_attribute_is_required_as_urdfdom_requires_it(tmp_path, attribute):
    link = LINK.format(name="a")
    start = link.index(f' {attribute}="')
    link = link[:start] + link[link.index('"', link.index('"', start) + 1) + 1:]
    with pytest.raises(SpecError, match=f"link 'a': <inertia {attribute}> is missing"):
        load_spec(urdf(tmp_path, links("base") + link + joint("j1", "base", "a")))


def test_a_mass_without_its_value_is_refused(tmp_path):
    body = links("base") + LINK.format(name="a").replace('<mass value="1"/>', "<mass/>") \
        + joint("j1", "base", "a")
    with pytest.raises(SpecError, match="link 'a': <mass value> is missing"):
        load_spec(urdf(tmp_path, body))


TRANSMISSION = ('<transmission type="SimpleTransmission" name="t1"><actuator name="m1"/>'
                '<joint name="{}"/><mechanicalReduction>1</mechanicalReduction></transmission>')


def test_a_urdf_with_transmissions_makes_the_joints_without_one_passive(tmp_path):
    """The lab's pendubot.urdf: Joint1 has a transmission, Joint2 none, its base welded to a
    'world' link it does not define (Gazebo's convention): a pendubot, joint 2 passive; a robot
    TOML's own 'passive' decides over the transmissions."""
    body = (links("base", "a", "b") + joint("weld", "world", "base", "fixed")
            + joint("j1", "base", "a") + joint("j2", "a", "b") + TRANSMISSION.format("j1"))
    path = urdf(tmp_path, body, "pendubot.urdf")
    spec = load_spec(path)
    assert spec.active == (0,) and spec.passive == (1,)
    assert spec.passive_source == "the URDF's <transmission> blocks"
    toml = tmp_path / "acro.toml"
    toml.write_text('name = "acro"\nurdf = "pendubot.urdf"\npassive = ["j1"]\n')
    spec = load_spec(toml)
    assert spec.passive == (0,) and spec.passive_source == ""
    toml.write_text('name = "pend"\nurdf = "pendubot.urdf"\n')
    assert load_spec(toml).passive == (1,)
    none = urdf(tmp_path, links("base", "a") + joint("j1", "base", "a")
                + TRANSMISSION.format("elsewhere"), "none.urdf")
    with pytest.raises(SpecError, match="drive none of the chain's joints"):
        load_spec(none)


def test_the_build_and_list_say_which_joints_the_transmissions_left_passive(tmp_path, capsys):
    from codegen.__main__ import main as codegen_main
    from ftsm_fast.__main__ import main

    body = (links("base", "a", "b") + joint("j1", "base", "a") + joint("j2", "a", "b")
            + TRANSMISSION.format("j1"))
    path = urdf(tmp_path, body, "pendubot.urdf")
    assert codegen_main(["build", "--model", str(path), "--out", str(tmp_path / "m")]) == 0
    assert "passive: 2 (j2), from the URDF's <transmission> blocks" in capsys.readouterr().out
    assert main(["list", "--model", str(tmp_path / "m" / "pendubot")]) == 0
    assert "joints j1, j2 (passive) (passive by the URDF's <transmission> blocks)" in \
        capsys.readouterr().out
