"""Bad robot descriptions fail with one clear message naming file, field and value."""

from __future__ import annotations

import textwrap

import numpy as np
import pytest

from ftsm_fast.core.parameters import validate_params
from ftsm_fast.core.validation import SpecError
from ftsm_fast.describe.descriptions import load_spec

LINK = 'a = 1.0\nl = 0.5\nm_l = 10.0\nI_l = 1.0\nm_m = 1.0\nI_m = 1.0\nk_r = 1.0\n'


def write(tmp_path, body: str) -> str:
    path = tmp_path / "bad.toml"
    path.write_text(textwrap.dedent(body))
    return str(path)


def arm(links: list[str], head: str = 'name = "x"\ng0 = 9.81\nf_s = 0.0\nf_d = 0.0\n') -> str:
    return head + "".join(f"[[link]]\n{body}" for body in links)


CASES = [
    ("missing key", arm([LINK.replace("m_l = 10.0\n", "")]), ["link 1", "'m_l'", "missing"]),
    ("unknown key", arm([LINK + "mass = 3\n"]), ["link 1", "'mass'", "unknown"]),
    ("unknown global", arm([LINK]) + "gravity = 1\n", ["'gravity'", "unknown"]),
    ("non-numeric", arm([LINK.replace("a = 1.0", 'a = "long"')]), ["'a'", "'long'", "number"]),
    ("boolean as number", arm([LINK.replace("l = 0.5", "l = true")]), ["'l'", "True"]),
    ("zero mass", arm([LINK.replace("m_l = 10.0", "m_l = 0.0")]), ["'m_l'", "0.0", "> 0"]),
    ("negative length", arm([LINK.replace("a = 1.0", "a = -1.0")]), ["'a'", "-1.0", "> 0"]),
    ("negative inertia", arm([LINK.replace("I_m = 1.0", "I_m = -2")]), ["'I_m'", "-2"]),
    ("negative gravity", arm([LINK], 'name = "x"\ng0 = -9.81\nf_s = 0\nf_d = 0\n'),
     ["'g0'", "-9.81", ">= 0"]),
    ("missing global", arm([LINK], 'name = "x"\ng0 = 9.81\nf_s = 0\n'), ["'f_d'", "missing"]),
    ("no active joint", arm([LINK], 'name = "x"\ng0 = 1\nf_s = 0\nf_d = 0\npassive = [1]\n'),
     ["'passive'", "active"]),
    ("passive index out of range", arm([LINK, LINK], 'name = "x"\ng0 = 1\nf_s = 0\nf_d = 0\n'
                                      'passive = [3]\n'), ["'passive'", "joint 3", "1..2"]),
    ("passive index not a number", arm([LINK, LINK], 'name = "x"\ng0 = 1\nf_s = 0\nf_d = 0\n'
                                      'passive = ["2"]\n'), ["'passive'", "'2'"]),
    ("no links", 'name = "x"\ng0 = 9.81\nf_s = 0\nf_d = 0\nlink = []\n', ["'link'", "at least"]),
    ("brake on active joint", arm([LINK, LINK], 'name = "x"\ng0 = 1\nf_s = 0\nf_d = 0\n'
                                 'brake = [2]\n'), ["'brake'", "joint 2", "not passive"]),
    ("too many links", arm([LINK] * 11), ["'link'", "11 links"]),
    ("not toml", "name = \n", ["not valid TOML"]),
    ("deep nesting", "x = " + "[" * 10_000 + "]" * 10_000 + "\n", ["nested too deeply"]),
] + [(f"model name {name!r}", arm([LINK], f'name = "{name}"\ng0 = 1\nf_s = 0\nf_d = 0\n'),
      ["'name'", reason]) for name, reason in [
    ("__init__", "lower-case ASCII letter"), ("arm_", "single underscores"),
    ("a__b", "single underscores"), ("_arm", "lower-case ASCII letter"),
    ("Arm", "lower-case ASCII letter"), ("bräm", "lower-case ASCII letter"),
    ("a" * 5000, "5000 characters; at most 40"), ("null", "reserved"), ("jac", "reserved"),
    ("class", "reserved"), ("arm-3", "lower-case ASCII letter"),
]]


@pytest.mark.parametrize("label, body, needles", CASES, ids=[c[0] for c in CASES])
def test_bad_description_names_file_field_and_value(tmp_path, label, body, needles):
    path = write(tmp_path, body)
    with pytest.raises(SpecError) as info:
        load_spec(path)
    message = str(info.value)
    assert path in message
    for needle in needles:
        assert needle in message, f"{label}: {needle!r} not in {message!r}"
    assert "\n" not in message


def test_utf8_byte_order_mark_is_accepted(tmp_path):
    path = tmp_path / "bom.toml"
    path.write_bytes(b"\xef\xbb\xbf" + arm([LINK, LINK]).encode())
    assert load_spec(path).m == 2


def test_ten_links_are_accepted(tmp_path):
    assert load_spec(write(tmp_path, arm([LINK] * 10))).m == 10


def test_unknown_embedded_model_lists_known_ones():
    with pytest.raises(SpecError, match="arm3"):
        load_spec("no_such_arm")


def test_embedded_arm3_is_the_papers_arm():
    spec = load_spec("arm3")
    assert spec.m == 3 and spec.passive == (2,) and spec.active == (0, 1)
    assert spec.links[2].brake
    values = dict(zip(spec.param_names, spec.param_values, strict=True))
    # Section IV, after eq. 87
    for i in (1, 2, 3):
        assert values[f"m_m{i}"] == 1 and values[f"m_l{i}"] == 10 and values[f"l{i}"] == 0.5
        assert values[f"I_l{i}"] == 1 and values[f"I_m{i}"] == 1 and values[f"k_r{i}"] == 1
    assert values["a1"] == values["a2"] == 1 and values["f_s"] == values["f_d"] == 0.001


def test_parameter_override_errors():
    spec = load_spec("arm3")
    names, values = spec.param_names, spec.param_values
    with pytest.raises(SpecError, match="unknown parameter 'm_l9'"):
        validate_params(names, values, {"m_l9": 1.0})
    with pytest.raises(SpecError, match="'m_l1' must be > 0, got -1"):
        validate_params(names, values, {"m_l1": -1})
    with pytest.raises(SpecError, match="'k_r3' must be finite"):
        validate_params(names, values, {"k_r3": float("nan")})
    with pytest.raises(SpecError, match="'m_l2' must be a number"):
        validate_params(names, values, {"m_l2": np.bool_(True)})
    out = validate_params(names, values, {"m_l1": 12.0})
    assert out[names.index("m_l1")] == 12.0


def test_numpy_numbers_are_parameter_values():
    spec = load_spec("arm3")
    out = validate_params(spec.param_names, spec.param_values,
                          {"m_l1": np.int64(12), "m_l2": np.float32(11.5)})
    assert out[spec.param_names.index("m_l1")] == 12.0
    assert out[spec.param_names.index("m_l2")] == 11.5


HUGE = "1" + "0" * 400  # a valid TOML integer that float64 cannot hold
DH_ROW = ('[[dh]]\ntype = "revolute"\na = 0.3\nalpha = 0.0\nd = 0.0\nmass = 1.0\n'
          'com = [0.1, 0.0, 0.0]\ninertia = [0.01, 0.0, 0.0, 0.01, 0.0, 0.01]\n')
DH_HEAD = 'name = "x"\nconvention = "standard"\n'
OVERFLOWS = [
    ("planar integer beyond float64", arm([LINK.replace("a = 1.0", f"a = {HUGE}")]),
     ["link 1", "'a'", "too large for float64"]),
    ("planar global beyond float64", arm([LINK], f'name = "x"\ng0 = {HUGE}\nf_s = 0\nf_d = 0\n'),
     ["'g0'", "too large for float64"]),
    ("planar products that overflow", arm([LINK.replace("a = 1.0", "a = 1e200").replace(
        "l = 0.5", "l = 1e200").replace("m_l = 10.0", "m_l = 1e200")]),
     ["link 1", "'a' = 1e+200 must lie in [-1e+09, 1e+09]"]),
    ("DH integer beyond float64", DH_HEAD + DH_ROW.replace("a = 0.3", f"a = {HUGE}"),
     ["row 1", "'a'", "too large for float64"]),
    ("DH length beyond the bound", DH_HEAD + DH_ROW.replace("a = 0.3", "a = 1e308"),
     ["row 1", "'a' = 1e+308 must lie in"]),
    ("DH gear ratio beyond the bound", DH_HEAD + DH_ROW + "I_m = 1.0\nk_r = 1e200\n",
     ["row 1", "'k_r' = 1e+200 must lie in"]),
    ("DH rotor inertia beyond the bound", DH_HEAD + DH_ROW + "I_m = 1e300\nk_r = 1e10\n",
     ["row 1", "'k_r' = 10000000000.0 must lie in"]),
    ("armature product beyond the bound", DH_HEAD + DH_ROW + "I_m = 1e5\nk_r = 1e5\n",
     ["row 1", "armature k_r² I_m = 1e+15", "exceeds 1e+09"]),
    ("DH com entry beyond float64", DH_HEAD + DH_ROW.replace("com = [0.1,", f"com = [{HUGE},"),
     ["row 1", "'com[0]'", "too large for float64"]),
]


@pytest.mark.parametrize("label, body, needles", OVERFLOWS, ids=[c[0] for c in OVERFLOWS])
def test_numbers_float64_cannot_hold_or_that_would_overflow_are_refused_by_field(
        tmp_path, label, body, needles):
    """Every description number goes through one reader: an integer beyond float64 is refused
    (it once raised OverflowError), and so is any magnitude beyond 1e9, whose products once
    overflowed to inf and stopped the build as 'B singular … move no mass'."""
    path = write(tmp_path, body)
    with pytest.raises(SpecError) as info:
        load_spec(path)
    for needle in [path, *needles]:
        assert needle in str(info.value), (needle, str(info.value))


def test_parameter_overrides_are_bounded_and_read_without_overflow():
    names, values = ("m_l1", "g0"), (1.0, 9.81)
    with pytest.raises(SpecError, match="'m_l1' = 1e\\+200 must lie in"):
        validate_params(names, values, {"m_l1": 1e200})
    with pytest.raises(SpecError, match="'g0' = 1000000.* is too large for float64"):
        validate_params(names, values, {"g0": int(HUGE)})


def test_a_manifests_default_parameters_are_validated_at_load(tmp_path):
    import json
    import shutil

    from ftsm_fast import load_model
    from ftsm_fast.core.manifest import builtin_models, model_folder

    assert "arm3" in builtin_models()
    folder = tmp_path / "arm3"
    shutil.copytree(model_folder("arm3")[0], folder, ignore=shutil.ignore_patterns("__pycache__"))
    manifest = json.loads((folder / "manifest.json").read_text())
    manifest["param_values"][manifest["param_names"].index("m_l1")] = -10.0
    (folder / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(SpecError, match=r"manifest.json: param_values: field 'm_l1' must be > 0,"
                                        r" got -10.0"):
        load_model(folder)


@pytest.mark.parametrize("home, words", [
    (0.3, "home must be a list of 3 joint positions"),
    ([[0.0, 0.0, 0.0]], "home must be a list of 3 joint positions"),
    ("000", "home must be a list of 3 joint positions"),
    ([True, False, True], "home\\[0\\] must be a number, got True"),
    ([0.0, "1", 0.0], "home\\[1\\] must be a number, got '1'"),
    ([0.0, [1.0], 0.0], "home\\[1\\] must be a number"),
    ([0.0, 0.0], "home must be a list of 3 joint positions"),
])
def test_a_track_home_is_validated_before_it_is_used(home, words):
    from ftsm_fast.core.scenarios import track

    with pytest.raises(ValueError, match=f"track: {words}"):
        track(3, (0, 1), (True, True, True), home=home)
