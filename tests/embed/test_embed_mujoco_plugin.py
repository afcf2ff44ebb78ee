"""The controller inside MuJoCo as an engine plugin (``ftsm_fast.embed.mujoco_plugin``): under
``mj_step`` alone it commands what our Python-driven MuJoCo loop commands (the same kernel, the
same robot, the same sample instants), restarts with ``mj_resetData``, survives
``mj_copyData``, holds its command between samples at a rate below MuJoCo's, and refuses bad
config values with MuJoCo's own error, naming the key; a plain C application runs it clean under
AddressSanitizer, LeakSanitizer and UBSan.

Stated tolerance: q, q̇ and u within 1e-9 of the Python-driven loop (measured: equal)."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from ftsm_fast.core.loader import load_model  # noqa: E402
from ftsm_fast.embed.mujoco_plugin import (  # noqa: E402
    FLAGS,
    SANITIZE,
    build_plugin,
    mujoco_dirs,
    scenario_mjcf,
)
from ftsm_fast.embed.mujoco_sim import plant_forces, run_mujoco  # noqa: E402
from ftsm_fast.sim.experiments import scenario_for  # noqa: E402

RUNNER = Path(__file__).resolve().parents[2] / "examples" / "mujoco" / "run_plugin.c"


@pytest.fixture(autouse=True)
def _in_a_temporary_folder(tmp_path, monkeypatch):
    """MuJoCo's default warning handler appends every warning (a refused config's too) to
    MUJOCO_LOG.TXT in the working folder."""
    monkeypatch.chdir(tmp_path)


@pytest.fixture(scope="module")
def arm3_plugin(tmp_path_factory):
    """arm3's library (laws step_locked and step_free), loaded once: a plugin name is
    registered for the life of the process."""
    lib = build_plugin("arm3", ["step_locked", "step_free"], tmp_path_factory.mktemp("plugin"))
    mujoco.mj_loadPluginLibrary(str(lib))
    return lib


def _run_plugin(model, xml: str, scenario: str, duration: float, userdata_ref=None):
    """Step the plugin's MJCF from keyframe ``start`` with the plant forces of the Python-driven
    loop (friction, load: applied forces, not control); returns q, q̇ before each step and the
    actuator force held over it, and the data."""
    mj = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(mj)
    mujoco.mj_resetDataKeyframe(mj, d, 0)
    sc = scenario_for(model, scenario)
    f_s = dict(zip(model.param_names, model.params, strict=True))["f_s"]
    tau = np.array(sc.tau, dtype=float)
    h = mj.opt.timestep
    steps = int(round(duration / h))
    q, qd, u = np.zeros((steps, mj.nq)), np.zeros((steps, mj.nv)), np.zeros((steps, mj.nu))
    for k in range(steps):
        q[k], qd[k] = d.qpos, d.qvel
        if userdata_ref is not None:
            userdata_ref(d, k * h)
        plant_forces(d, f_s, tau, k * h)
        mujoco.mj_step(mj, d)
        u[k] = d.actuator_force
    return q, qd, u, d


def _moving(model, scenario):
    sc = scenario_for(model, scenario)
    return [j for j in range(model.m) if sc.free or j not in model.passive]


@pytest.mark.parametrize("scenario", ["A2", "B"])
def test_the_plugin_under_mj_step_commands_what_the_python_loop_commands(arm3_plugin, scenario):
    """A2 (law 44, the braked joint locked in MuJoCo) and B (law 58, no brake), 1 s at 10 kHz."""
    model = load_model("arm3")
    q, qd, u, d = _run_plugin(model, scenario_mjcf(model, scenario), scenario, 1.0)
    ref = run_mujoco(scenario, duration=1.0, model=model)
    keep = _moving(model, scenario)
    assert np.abs(q - ref.q[:, keep]).max() <= 1e-9
    assert np.abs(qd - ref.qd[:, keep]).max() <= 1e-9
    assert np.abs(u - ref.u).max() <= 1e-9 * max(1.0, np.abs(ref.u).max())
    assert np.abs(ref.u).max() > 1.0  # it did command something
    state = d.plugin_state
    assert state[0] == 1 and state[2] == 9_999 and state[4] == 0  # started, k, no fault


def test_a_sample_rate_below_mujocos_holds_the_command_between_samples(arm3_plugin):
    """1 kHz control on MuJoCo's 0.1 ms steps: the command changes every 10th step only, as the
    Python loop that steps MuJoCo 10 times per sample."""
    model = load_model("arm3")
    xml = scenario_mjcf(model, "A2", rate=1000.0, substeps=10)
    q, _, u, _ = _run_plugin(model, xml, "A2", 0.5)
    ref = run_mujoco("A2", duration=0.5, model=model, rate=1000.0, substeps=10)
    assert np.abs(q[::10] - ref.q[:, :2]).max() <= 1e-9
    assert np.abs(u[::10] - ref.u).max() <= 1e-9 * np.abs(ref.u).max()
    held = u.reshape(-1, 10, 2)
    assert np.all(held == held[:, :1, :])


def test_the_reference_from_userdata_gives_the_sine_references_run(arm3_plugin):
    model = load_model("arm3")
    sc = scenario_for(model, "A2")
    xml = scenario_mjcf(model, "A2").replace('value="sine"', 'value="userdata"')
    xml = xml.replace("<option ", '<size nuserdata="6"/>\n  <option ')

    def write_reference(d, t):
        qr, qdr, qddr = sc.reference(t)
        d.userdata[:] = np.concatenate([qr, qdr, qddr])

    q_sine, _, u_sine, _ = _run_plugin(model, scenario_mjcf(model, "A2"), "A2", 0.3)
    q_user, _, u_user, _ = _run_plugin(model, xml, "A2", 0.3, write_reference)
    assert np.abs(q_user - q_sine).max() <= 1e-9
    assert np.abs(u_user - u_sine).max() <= 1e-9 * np.abs(u_sine).max()


def test_reset_restarts_the_controller_and_a_copy_runs_on_alike(arm3_plugin):
    model = load_model("arm3")
    mj = mujoco.MjModel.from_xml_string(scenario_mjcf(model, "A2"))
    d = mujoco.MjData(mj)
    runs = []
    for _ in range(2):
        mujoco.mj_resetDataKeyframe(mj, d, 0)
        assert d.plugin_state[0] == 0  # not started: the next evaluation is sample 0
        mujoco.mj_step(mj, d, nstep=2000)
        runs.append((d.qpos.copy(), d.plugin_state.copy()))
    assert np.array_equal(runs[0][0], runs[1][0]) and np.array_equal(runs[0][1], runs[1][1])
    twin = mujoco.MjData(mj)
    mujoco.mj_copyData(twin, mj, d)  # (no copy callback: the configuration is the model's)
    mujoco.mj_step(mj, d, nstep=500)
    mujoco.mj_step(mj, twin, nstep=500)
    assert np.array_equal(d.qpos, twin.qpos) and np.array_equal(d.plugin_state, twin.plugin_state)


def test_under_mj_step_alone_the_arm_tracks(arm3_plugin):
    """No Python between steps (``nstep``): law 44 drives e(t) to the tracking band of A2."""
    model = load_model("arm3")
    mj = mujoco.MjModel.from_xml_string(scenario_mjcf(model, "A2"))
    d = mujoco.MjData(mj)
    mujoco.mj_resetDataKeyframe(mj, d, 0)
    mujoco.mj_step(mj, d, nstep=30_000)  # 3 s
    q_ref = scenario_for(model, "A2").reference(d.time)[0]
    assert np.abs(d.qpos - q_ref).max() < 5e-3


def _with(xml: str, key: str, value: str) -> str:
    out, n = re.subn(f'<config key="{key}" value="[^"]*"/>',
                     f'<config key="{key}" value="{value}"/>', xml)
    assert n == 1
    return out


BAD = [("gains", "1 2 3", "expected 9 numbers, got 3"),
       ("gains", "2 5.2 2.9 1 0.4 1.6666666666666667 1 -2 0", "gain phi = -2 is outside"),
       ("gains", "nan 5.2 2.9 1 0.4 1.6666666666666667 1 2 0", "not a list of finite numbers"),
       ("rate", "0", "sample rate must be > 0"),
       ("rate", "20000", "at most 1/timestep"),
       ("rate", "fast", "not a list of finite numbers"),
       ("rate", "3000", "a whole number of time steps"),
       ("params", "1 2", "expected 24 numbers"),
       ("joints", "joint1 elbow 1.0", "no joint 'elbow'"),
       ("joints", "joint1 joint2", "fewer names"),
       ("joints", "joint1 joint1 1.0", "named twice"),
       ("joints", "joint1 " + "j" * 70 + " 1.0", "no joint '" + "j" * 70 + "'"),
       ("delta0", "1 2 3", "expected 2 numbers (or one), got 3"),
       ("reference", "mocap", "one of 'sine'"),
       ("reference", "userdata", 'nuserdata="6"')]


@pytest.mark.parametrize("key, value, said", BAD, ids=[f"{k}={v}" for k, v, _ in BAD])
def test_a_bad_config_value_is_refused_when_the_data_is_made(arm3_plugin, key, value, said):
    """MuJoCo's compiler makes a data to check the model: the plugin's refusal is its error."""
    xml = _with(scenario_mjcf(load_model("arm3"), "A2"), key, value)
    with pytest.raises(ValueError, match="plugin->init failed") as refused:
        mujoco.MjModel.from_xml_string(xml)
    assert f"ftsm_fast.arm3.step_locked: config {key} = '{value[:60]}'" in str(refused.value)
    assert said in str(refused.value)


def test_a_nonpositive_mass_is_refused_naming_the_parameter(arm3_plugin):
    model = load_model("arm3")
    params = model.params.copy()
    params[model.param_names.index("m_l2")] = -1.0
    xml = _with(scenario_mjcf(model, "A2"), "params", " ".join(map(repr, params.tolist())))
    with pytest.raises(ValueError, match="parameter m_l2 = -1 must be > 0"):
        mujoco.MjModel.from_xml_string(xml)


def test_the_plugin_drives_its_joints_beside_actuators_of_other_shapes(arm3_plugin):
    """An orientation servo on a ball joint (3 controls, 3 force outputs) listed before the
    plugin's actuators: u lands on joints 1 and 2, as the plugin's state holds it."""
    xml = scenario_mjcf(load_model("arm3"), "B")
    xml = xml.replace("  </worldbody>", '    <body name="wrist" pos="5 0 0">\n'
                      '      <joint name="ball" type="ball"/>\n'
                      '      <inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/>\n'
                      "    </body>\n  </worldbody>")
    xml = xml.replace("  <actuator>\n", '  <actuator>\n    <orientation joint="ball" kp="1"/>\n')
    xml = re.sub(r"  <keyframe>.*</keyframe>\n", "", xml, flags=re.S)
    mj = mujoco.MjModel.from_xml_string(xml)
    assert mj.nu > mj.nactuator  # the case: controls and actuators differ
    d = mujoco.MjData(mj)
    d.qpos[:3] = [0.5, 0.0, 0.5]
    mujoco.mj_step(mj, d, nstep=10)
    u = d.plugin_state[5:7]
    assert np.abs(u).max() > 0
    arm = [mj.jnt_dofadr[mj.joint(f"joint{i}").id] for i in (1, 2)]
    assert np.array_equal(d.qfrc_actuator[arm], u)


def test_a_law_for_more_joints_than_the_active_ones_is_refused(tmp_path):
    with pytest.raises(ValueError, match="step_full.*command more joints"):
        build_plugin("arm3", ["step_full"], tmp_path)


def test_an_unknown_config_key_is_refused_by_mujocos_parser(arm3_plugin):
    xml = scenario_mjcf(load_model("arm3"), "A2").replace('key="rate"', 'key="speed"')
    with pytest.raises(ValueError, match="unrecognized attribute 'plugin:speed'"):
        mujoco.MjModel.from_xml_string(xml)


def test_an_actuator_on_a_joint_the_law_does_not_drive_is_refused(arm3_plugin):
    xml = scenario_mjcf(load_model("arm3"), "B")  # no brake: joint 3 moves, the law drives 1, 2
    xml = xml.replace('<plugin name="u2" joint="joint2"', '<plugin name="u2" joint="joint3"')
    with pytest.raises(ValueError, match="actuator 1 .u2. acts on no active joint"):
        mujoco.MjModel.from_xml_string(xml)


def test_a_second_build_of_the_model_loads_beside_the_first(arm3_plugin, tmp_path, capfd):
    """MuJoCo holds one plugin per name in a process: a later library of the same model adds
    its other laws and leaves the names registered already to the first (a warning, no error)."""
    lib = build_plugin("arm3", ["step_locked", "step_sat"], tmp_path)
    mujoco.mj_loadPluginLibrary(str(lib))
    out = capfd.readouterr()
    assert "ftsm_fast.arm3.step_locked is registered already" in out.out + out.err
    xml = scenario_mjcf(load_model("arm3"), "A2", "step_sat")
    mj = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(mj)
    mujoco.mj_resetDataKeyframe(mj, d, 0)
    mujoco.mj_step(mj, d, nstep=100)
    assert d.plugin_state[2] == 99 and np.abs(d.actuator_force).max() > 0


@pytest.mark.slow
def test_the_ur5_plugin_commands_what_the_python_loop_commands(tmp_path):
    """A spatial chain: the UR5's ``track`` (law 44, all six joints driven), 0.5 s."""
    model = load_model("ur5")
    mujoco.mj_loadPluginLibrary(str(build_plugin(model, ["step_locked"], tmp_path)))
    q, qd, u, _ = _run_plugin(model, scenario_mjcf(model, "track"), "track", 0.5)
    ref = run_mujoco("track", duration=0.5, model=model)
    assert np.abs(q - ref.q).max() <= 1e-9 and np.abs(qd - ref.qd).max() <= 1e-9
    assert np.abs(u - ref.u).max() <= 1e-9 * np.abs(ref.u).max()


def _runner(tmp_path: Path, *extra: str) -> Path:
    include, libmujoco = mujoco_dirs()
    exe = tmp_path / "run_plugin"
    cmd = ["cc", "-std=c99", "-O1", "-Wall", "-Wextra", "-Werror", *extra, f"-I{include}",
           str(RUNNER), str(libmujoco), f"-Wl,-rpath,{libmujoco.parent}", "-lm", "-o", str(exe)]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return exe


@pytest.mark.slow
def test_a_c_application_runs_the_plugin_clean_under_sanitizers(tmp_path):
    """examples/mujoco/run_plugin.c and the plugin, both built with AddressSanitizer and UBSan
    (LeakSanitizer on): 0.5 s of A2, then a model whose config is refused."""
    lib = build_plugin("arm3", ["step_locked"], tmp_path, sanitize=True)
    assert "-Werror" in FLAGS and "-Wextra" in FLAGS and SANITIZE[0].startswith("-fsanitize")
    exe = _runner(tmp_path, "-fsanitize=address,undefined", "-fno-sanitize-recover=all")
    model = load_model("arm3")
    good = tmp_path / "a2.xml"
    good.write_text(scenario_mjcf(model, "A2"))
    bad = tmp_path / "bad.xml"
    bad.write_text(_with(good.read_text(), "gains", "1 2"))
    env = {"ASAN_OPTIONS": "detect_leaks=1:halt_on_error=1", "PATH": "/usr/bin:/bin",
           "UBSAN_OPTIONS": "halt_on_error=1"}
    run = subprocess.run([str(exe), str(lib), str(good), "0.5"], capture_output=True, text=True,
                         env=env, cwd=tmp_path)
    assert run.returncode == 0, run.stderr[-3000:]
    assert "Sanitizer" not in run.stderr and "runtime error" not in run.stderr
    lines = dict(line.partition(" ")[::2] for line in run.stdout.splitlines())
    assert lines["steps"] == "5000"
    assert lines["copy_steps_alike"] == "1"  # mj_copyData, under LeakSanitizer too
    state = np.array(lines["plugin_state"].split(), dtype=float)
    assert state[0] == 1 and state[2] == 4999 and state[4] == 0
    refused = subprocess.run([str(exe), str(lib), str(bad), "0.5"], capture_output=True,
                             text=True, env=env, cwd=tmp_path)
    assert refused.returncode == 1, refused.stderr[-3000:]
    assert "config gains = '1 2': expected 9 numbers, got 2" in refused.stderr
    assert "Sanitizer" not in refused.stderr
    usage = subprocess.run([str(exe), str(lib), str(good), "-1"], capture_output=True,
                           text=True, env=env)
    assert usage.returncode == 2 and "usage" in usage.stderr


def test_time_set_back_without_a_reset_restarts_the_run_there(arm3_plugin):
    """The one clock is the time since the run started: a time set back before the last sample
    (no mj_resetData) starts a new run at once — sample 0 again, e(0) of that state — instead of
    holding the old command until the old clock is reached."""
    model = load_model("arm3")
    mj = mujoco.MjModel.from_xml_string(scenario_mjcf(model, "A2"))
    d = mujoco.MjData(mj)
    mujoco.mj_resetDataKeyframe(mj, d, 0)
    mujoco.mj_step(mj, d, nstep=2000)
    fresh = mujoco.MjData(mj)
    mujoco.mj_resetDataKeyframe(mj, fresh, 0)
    d.qpos[:], d.qvel[:], d.time = fresh.qpos, fresh.qvel, 0.0  # set back, no reset
    mujoco.mj_step(mj, d, nstep=300)
    mujoco.mj_step(mj, fresh, nstep=300)
    assert d.plugin_state[2] == fresh.plugin_state[2] == 299  # sampling from k = 0 again
    assert np.array_equal(d.actuator_force, fresh.actuator_force)


def test_a_non_finite_first_sample_is_not_taken_as_the_start(arm3_plugin):
    model = load_model("arm3")
    mj = mujoco.MjModel.from_xml_string(scenario_mjcf(model, "A2"))
    d = mujoco.MjData(mj)
    mujoco.mj_resetDataKeyframe(mj, d, 0)
    good = d.qpos.copy()
    d.qpos[0] = np.nan
    mujoco.mj_forward(mj, d)
    assert d.plugin_state[0] == 0 and d.plugin_state[4] == 1 and not d.actuator_force.any()
    d.qpos[:] = good
    mujoco.mj_step(mj, d, nstep=100)
    assert d.plugin_state[4] == 0 and np.isfinite(d.plugin_state).all()
    assert np.abs(d.actuator_force).max() > 0


def test_law31s_mjcf_is_accepted_by_its_own_plugin_with_the_kernels_gain_layout(tmp_path):
    """Law 31's kernel takes 11 gains (each exponent as numerator and denominator): the plugin's
    defaults and checks follow that vector, so its own MJCF loads and a sample does not fault."""
    model = load_model("arm3")
    slots = model.controllers["law31"].gain_slots()
    assert tuple(s["name"] for s in slots) == model.controllers["law31"].gain_vector
    lib = build_plugin(model, ["law31"], tmp_path)
    mujoco.mj_loadPluginLibrary(str(lib))
    for xml in (scenario_mjcf(model, "A2", "law31"),
                re.sub(r'<config key="gains" value="[^"]*"/>', "",
                       scenario_mjcf(model, "A2", "law31"))):  # the defaults
        mj = mujoco.MjModel.from_xml_string(xml)
        d = mujoco.MjData(mj)
        mujoco.mj_resetDataKeyframe(mj, d, 0)
        mujoco.mj_step(mj, d, nstep=50)
        assert d.plugin_state[4] == 0 and np.abs(d.actuator_force).max() > 0


def test_every_law_built_into_a_folder_stays_loadable(tmp_path):
    """A second build into the folder (another law) keeps the first law in the library, so the
    first MJCF still finds its plugin."""
    model = load_model("arm3")
    build_plugin(model, ["step_tanh"], tmp_path)
    lib = build_plugin(model, ["step_implicit"], tmp_path)
    assert (tmp_path / "libftsm_fast_arm3.laws.json").read_text().strip() == \
        '["step_tanh", "step_implicit"]'
    mujoco.mj_loadPluginLibrary(str(lib))
    for law in ("step_tanh", "step_implicit"):
        mj = mujoco.MjModel.from_xml_string(scenario_mjcf(model, "A2", law))
        d = mujoco.MjData(mj)
        mujoco.mj_resetDataKeyframe(mj, d, 0)
        mujoco.mj_step(mj, d, nstep=10)
        assert d.plugin_state[4] == 0
