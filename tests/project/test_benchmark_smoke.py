"""`python -m benchmarks` with tiny counts: every variant computes the same step as ours and the
JSON has its documented shape. Correctness only: no timing assertions."""

from __future__ import annotations

import pytest

from benchmarks.harness import TOLERANCE, markdown, run

VARIANTS = {"numba_py", "py_call", "numba_loop", "numba_loop_unchecked", "numba_loop_raw",
            "c_loop", "c_loop_raw", "casadi_numpy", "casadi_buffer", "lambdify",
            "pinocchio_numpy"}


@pytest.mark.slow
def test_every_variant_computes_the_same_step_and_json_shape(tmp_path):
    from benchmarks.figures import latency_figure, scaling_figure

    latencies: dict = {}
    res = run(quick=True, progress=lambda _: None, rounds=1, counts={k: 20 for k in VARIANTS},
              scaling_ms=(2,), closed_loop=False, with_robots=False, latencies=latencies)
    assert set(latencies) == VARIANTS and all(len(v) == 20 for v in latencies.values())
    for path in (latency_figure(latencies, tmp_path / "latency.png"),
                 scaling_figure(res, tmp_path / "scaling.png")):
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert 0 < res["step"]["py_call_over_c_loop"]
    step = res["step"]
    assert VARIANTS <= set(step["variants"])
    for name, err in step["correctness_max_rel_error"].items():
        assert err <= TOLERANCE, name
    for name in VARIANTS:  # pinocchio_cpp is None unless its C++ build is cached
        assert {"median_ns", "p99_ns", "p999_ns", "max_ns"} <= set(step["variants"][name])
    assert 0 < step["lower_bound_ns"] < step["lower_bound_raw_ns"]
    assert sum(step["ops"].values()) < sum(step["ops_raw"].values())
    assert {"numba_loop", "c_loop"} <= set(step["raw_over_lumped"])
    assert step["numba_loop_over_c_loop"] > 0
    assert isinstance(step["entry_checks_ns"], float)
    assert {"machine", "step", "scaling", "closed_loop"} <= set(res)
    assert res["scaling"] and {"m", "ops", "ns", "build_s"} <= set(res["scaling"][0])
    assert "| numba_loop |" in markdown(res)


@pytest.mark.slow
def test_the_robots_section_builds_times_and_reports_every_documented_key():
    from benchmarks.robots import robots

    res = robots(10, None, progress=lambda _: None, names=("ur5",))
    row = res["ur5"]
    assert row["dof"] == 6 and row["passive_joint"] == "wrist_2_joint"
    assert {"build_s", "build_peak_mib", "ops", "ns_forward_dynamics", "ns_mass_matrix_inv",
            "ns_step", "ns_step_passive", "ns_pinocchio_aba", "ns_pinocchio_minv_nle",
            "ns_inverse_dynamics", "ns_pinocchio_codegen_aba", "ns_pinocchio_codegen_rnea",
            "inverse_dynamics_over_codegen_rnea"} <= set(row)
    assert row["ops"]["step_passive"] > 0 and row["ns_pinocchio_aba"] is None  # no peer given
    assert row["ops"]["inverse_dynamics"] > 0 and row["ns_inverse_dynamics"] > 0
    assert row["ns_pinocchio_codegen_aba"] is None
    # interleaved rounds: every figure is a median with its spread; no peer, no peer ratio
    from benchmarks.robots import ROUNDS

    assert row["rounds"] == ROUNDS
    fd = row["spread"]["forward_dynamics"]
    assert fd["min"] <= fd["median"] == row["ns_forward_dynamics"] <= fd["max"]
    ratio = row["spread"]["step_passive_over_forward_dynamics"]
    assert ratio["median"] == row["step_passive_over_forward_dynamics"] > 0
    assert "forward_dynamics_over_codegen_aba" not in row["spread"]
    kept = row["formulations"]["forward_dynamics"]
    assert kept["ops"][kept["kept"]] == min(kept["ops"].values()) == row["ops"]["forward_dynamics"]


@pytest.mark.slow
def test_the_first_use_section_times_every_command_cold_then_warm():
    from benchmarks.first_use import TARGETS_S, first_use

    res = first_use(quick=True, progress=lambda _: None)
    assert res["build_s"] is None and res["met"]["build"] is None
    commands = {"simulate", "simulate_first_install", "py_call", "fmu", "load_step"}
    assert set(res["cold_s"]) == set(res["warm_s"]) == commands
    assert all(v > 0 for v in [*res["cold_s"].values(), *res["warm_s"].values()])
    assert set(res["met"]) == set(TARGETS_S)


def test_the_pinocchio_peer_gets_pinocchios_own_model_of_the_urdf():
    """The text the C++ peer reads is Pinocchio's model of the same file: rebuilt in Python from
    that text, its aba equals pin.aba of the parsed URDF."""
    import numpy as np
    import pinocchio as pin

    from benchmarks.robots import pinocchio_text

    for robot in ("ur5", "panda"):
        model = pin.Model()
        parent = 0
        for k, line in enumerate(pinocchio_text(robot).splitlines()):
            kind, *v = line.split()
            v = [float(x) for x in v]
            joint = {"RX": pin.JointModelRX, "RY": pin.JointModelRY, "RZ": pin.JointModelRZ,
                     "PX": pin.JointModelPX, "PY": pin.JointModelPY, "PZ": pin.JointModelPZ
                     }[kind]() if kind not in ("RU", "PU") else \
                {"RU": pin.JointModelRevoluteUnaligned,
                 "PU": pin.JointModelPrismaticUnaligned}[kind](np.array(v[:3]))
            place = pin.SE3(np.array(v[3:12]).reshape(3, 3), np.array(v[12:15]))
            parent = model.addJoint(parent, joint, place, f"j{k}")
            six = v[19:25]
            tensor = np.array([[six[0], six[1], six[2]], [six[1], six[3], six[4]],
                               [six[2], six[4], six[5]]])
            model.appendBodyToJoint(parent, pin.Inertia(v[15], np.array(v[16:19]), tensor),
                                    pin.SE3.Identity())
            model.armature[k] = v[25]
            if k == 0:
                model.gravity.linear = np.array(v[26:29])
        from ftsm_fast import load_model

        ours = load_model(robot)
        q, qd, tau = np.full(ours.m, 0.3), np.full(ours.m, -0.2), np.ones(ours.m)
        a = pin.aba(model, model.createData(), q, qd, tau)
        assert np.allclose(a, ours.forward_dynamics(q, qd, tau), rtol=1e-10, atol=1e-10)


@pytest.mark.slow
def test_the_campaign_section_reports_every_documented_key():
    from benchmarks.campaign import campaign_section

    res = campaign_section(4, progress=lambda _: None, cores=2, memory_runs=(200, 2000))
    assert {"runs_per_s_1", "runs_per_s_all", "overhead_1", "scaling_efficiency",
            "plain_loop_s_per_run", "workers_1", "finish_memory"} <= set(res)
    memory = res["finish_memory"]
    assert memory["runs"] == [200, 2000] and memory["large_over_small"] > 0
    assert memory["runs_2000"]["peak_rss_mib"] > 0
    assert res["runs_per_s_1"] > 0 and res["plain_loop_s_per_run"] > 0


@pytest.mark.slow
def test_the_quick_robots_section_times_the_built_model_and_builds_nothing(monkeypatch):
    from benchmarks import robots as robots_module

    def no_build(*_):
        raise AssertionError("--quick must not build")

    monkeypatch.setattr(robots_module, "build_model", no_build)
    row = robots_module.robots(10, None, progress=lambda _: None, names=("ur5",),
                               builds=False)["ur5"]
    assert row["build_s"] is None and row["ns_step_passive"] is None
    assert row["ops"]["step_passive"] is None and row["step_passive_over_forward_dynamics"] is None
    assert row["ns_step"] > 0 and row["ns_forward_dynamics"] > 0


def test_deploy_cycle_benchmark_times_both_cases():
    from benchmarks.deploy import cycle_section
    from benchmarks.deploy import markdown as deploy_markdown

    r = cycle_section(calls=100)
    for case in ("back_to_back", "as_in_the_loop"):
        for c in (r[case]["fused"], r[case]["composed"], *r[case]["parts"].values()):
            assert 0 < c["median"] <= c["p99_9"] <= c["max"]
        assert set(r[case]["parts"]) == {"state_in", "cycle", "command_out"}
    assert set(r["targets_met"]) == {"median", "p99_9"}
    assert "sleep between cycles" in deploy_markdown(r)


@pytest.mark.slow
def test_the_embedding_section_times_every_route_side_by_side():
    from benchmarks.embedding import embedding, markdown

    res = embedding(quick=True, progress=lambda _: None, repeats=1)
    assert [r["model"] for r in res["mujoco"]] == ["arm3"]
    for r in res["mujoco"]:
        assert r["ns_mj_step_motors"]["median"] > 0 and r["ns_mj_step_plugin"]["median"] > 0
        assert r["ns_python_loop_sample"]["median"] > 0
    assert res["fmu"]["ns_do_step"]["median"] > 0
    assert res["drake"]["us_sample_closed_loop"]["median"] > 0
    assert "| arm3 A2 |" in markdown(res)


@pytest.mark.slow
def test_the_regressor_form_is_counted_on_expressions_that_equal_our_kernels():
    from benchmarks.regressor_ops import regressor_form_ops

    row = regressor_form_ops("ur5")
    assert set(row["regressor_form_ops"]) == {"gravity", "mass_matrix", "inverse_dynamics"}
    assert max(row["max_relative_difference_from_our_kernels"].values()) < 1e-12
    assert all(v > 0 for v in row["lumped_kernel_ops"].values())
