"""Every command line refuses impossible values before any work, with argparse-style errors
naming the argument; 0 is never read as "default"."""

from __future__ import annotations

import subprocess
import sys

import pytest

from ftsm_fast.__main__ import main

REFUSED = [
    (["simulate", "A1", "--duration", "0"], "argument --duration: 0 must be finite and in (0"),
    (["simulate", "A1", "--rate", "0"], "argument --rate: 0 must be finite"),
    (["simulate", "A1", "--substeps", "0"], "argument --substeps: 0 must be in [1, 1000]"),
    (["simulate", "A1", "--substeps", "-5"], "argument --substeps: -5 must be in [1, 1000]"),
    (["simulate", "A1", "--substeps", "10000000"], "argument --substeps: 10000000 must be in"),
    (["simulate", "A1", "--duration", "inf"], "argument --duration: inf must be finite"),
    (["simulate", "A1", "--rate", "inf"], "argument --rate: inf must be finite"),
    (["simulate", "A1", "--rate", "1e12"], "argument --rate: 1e12 must be finite and in (0, 1e+0"),
    (["simulate", "A1", "--rate", "fast"], "argument --rate: not a number: 'fast'"),
    (["simulate", "A1", "--delta-dot", "0.5"], "argument --delta-dot: invalid int value"),
    (["simulate", "A1", "--width", "-1"], "argument --width: -1 must be finite"),
    (["mujoco", "A1", "--duration", "0"], "argument --duration: 0 must be finite"),
    (["reproduce", "--duration", "nan"], "argument --duration: nan must be finite"),
    (["simulate", "A1", "--plant-scale", "m_l2=-1"], "argument --plant-scale: m_l2=-1: the factor"
                                                     " must be finite and in [0.001, 1000]"),
    (["simulate", "A1", "--plant-scale", "m_l2=0"], "m_l2=0: the factor must be finite"),
    (["simulate", "A1", "--plant-scale", "g0=1e-320"], "g0=1e-320: the factor must be finite"),
    (["simulate", "A1", "--plant-scale", "m_l2"], "argument --plant-scale: expects NAME=FACTOR,"
                                                  " got 'm_l2'"),
    (["simulate", "A1", "--plant-scale", "m_l2=abc"], "not a number: 'abc'"),
    (["simulate", "A1", "--plant-scale", "m_l2=2", "m_l2=3"], "m_l2 given more than once"),
    (["simulate", "A1", "--switching", "sat", "--controller", "step_locked"],
     "argument --switching: picks the law-44 step"),
    (["simulate", "B", "--switching", "sat"], "argument --switching: picks the law-44 step"),
    (["simulate", "A1", "--out", "x"], "argument --out: only used with --plot"),
    (["mujoco", "A1", "--out", "x"], "argument --out: only used with --plot"),
    (["reproduce", "--out", ""], "argument --out: an empty path is not a path"),
]


@pytest.mark.parametrize("argv, message", REFUSED, ids=[" ".join(a) for a, _ in REFUSED])
def test_impossible_values_are_refused_by_the_parser(capsys, argv, message):
    with pytest.raises(SystemExit) as info:
        main(argv)
    assert info.value.code == 2
    assert message in capsys.readouterr().err


LIBRARY_REFUSED = [
    (["simulate", "A1", "--duration", "1e-9"], "duration = 1e-09 s is shorter than one sample"),
    (["simulate", "A1", "--duration", "1e5"], "at most 2e+06 are recorded in one run"),
    (["simulate", "A1", "--duration", "100", "--substeps", "1000"], "1e+09 RK4 steps; at most"),
    (["simulate", "A1", "--plant-scale", "m_l9=2"], "unknown parameter 'm_l9'"),
    (["simulate", "A1", "--width", "0.1"], "gains ['width'] do not apply to controller 'step'"),
    (["simulate", "B", "--controller", "step"], "controller 'step' (observer (eqs. 16–18) + law"
                                                " 44) does not apply to scenario B"),
    (["simulate", "A1", "--controller", "step_free"], "does not apply to scenario A1"),
    (["mujoco", "A1", "--controller", "foo"], "has no controller 'foo' (controllers: step,"),
]


@pytest.mark.parametrize("argv, message", LIBRARY_REFUSED,
                         ids=[" ".join(a) for a, _ in LIBRARY_REFUSED])
def test_values_the_run_cannot_take_are_refused_before_it_starts(capsys, argv, message):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and message in err


def test_the_library_refuses_a_scaled_plant_that_is_not_physical():
    from ftsm_fast.core.validation import SpecError
    from ftsm_fast.sim.experiments import run_scenario

    with pytest.raises(SpecError, match="'m_l2' must be > 0, got -10.0"):
        run_scenario("A1", duration=0.01, plant_scale={"m_l2": -1.0})


def test_the_codegen_command_line_refuses_bad_paths_and_names(tmp_path, capsys):
    from codegen.__main__ import main as codegen_main

    afile = tmp_path / "afile"
    afile.write_text("x")
    for argv, message in ((["build", "--out", str(afile)], "exists and is not a folder"),
                          (["build", "--out", ""], "an empty path is not a path"),
                          (["build", "--model", ""], "an empty path is not a path")):
        with pytest.raises(SystemExit) as info:
            codegen_main(argv)
        assert info.value.code == 2 and message in capsys.readouterr().err, argv
    with pytest.raises(SystemExit) as info:
        main(["fmu", "--model", ""])
    assert info.value.code == 2 and "an empty path is not a path" in capsys.readouterr().err


def test_the_generators_aliases_hand_over_to_the_runtimes_command_line(tmp_path):
    """``python -m codegen fmu|mujoco-plugin|identify|excite`` run ``python -m ftsm_fast``'s
    command: the same refusal, the same exit code, in the runtime's words."""
    proc = subprocess.run([sys.executable, "-m", "codegen", "fmu", "--model", ""],
                          capture_output=True, text=True)
    assert proc.returncode == 2
    assert "usage: python -m ftsm_fast fmu" in proc.stderr
    assert "an empty path is not a path" in proc.stderr


def test_an_output_path_that_is_a_file_or_read_only_is_refused_before_the_run(tmp_path, capsys):
    afile = tmp_path / "file"
    afile.write_text("x")
    with pytest.raises(SystemExit):
        main(["simulate", "A1", "--plot", "--out", str(afile)])
    assert "argument --out:" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["reproduce", "--out", str(afile)])
    assert f"argument --out: {afile} exists and is not a folder" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["simulate", "A1", "--plot", "--out", str(afile / "sub")])
    assert "argument --out: cannot write into" in capsys.readouterr().err


def test_benchmarks_check_their_output_files_before_the_run(tmp_path, capsys):
    from benchmarks.__main__ import main as bench_main

    with pytest.raises(SystemExit):
        bench_main(["--quick", "--json", str(tmp_path)])
    assert f"argument --json: {tmp_path} is a folder" in capsys.readouterr().err
    (tmp_path / "a_file").write_text("x")
    with pytest.raises(SystemExit):
        bench_main(["--quick", "--md", str(tmp_path / "a_file" / "x.md")])
    assert "argument --md:" in capsys.readouterr().err


def test_an_unwritable_output_folder_is_refused(capsys):
    # /proc takes no new files, whoever runs the test (root included)
    with pytest.raises(SystemExit):
        main(["reproduce", "--out", "/proc"])
    assert "argument --out: cannot write into /proc" in capsys.readouterr().err


@pytest.mark.parametrize("argv, usage, hint", [
    (["simulate", "A1", "--durration", "2"], "usage: python -m ftsm_fast simulate",
     "unrecognized option --durration: did you mean --duration?"),
    (["campaign", "spec.toml", "--outt", "x"], "usage: python -m ftsm_fast campaign",
     "unrecognized option --outt: did you mean --out?"),
    (["mujoco", "A2", "--controler=step"], "usage: python -m ftsm_fast mujoco",
     "unrecognized option --controler: did you mean --controller?"),
    (["simulate", "A1", "--zzz"], "usage: python -m ftsm_fast simulate",
     "unrecognized option --zzz (options: --amp,"),
])
def test_an_unknown_option_gets_the_subcommands_usage_and_the_closest_option(capsys, argv,
                                                                              usage, hint):
    with pytest.raises(SystemExit) as info:
        main(argv)
    err = capsys.readouterr().err
    assert info.value.code == 2 and usage in err and hint in err


def test_an_abbreviation_argparse_accepts_is_not_called_unknown(capsys):
    from ftsm_fast.__main__ import parse

    assert parse(["simulate", "A1", "--dur", "0.5"]).duration == 0.5


def test_simulates_help_shows_the_scenario_as_required_and_explains_every_option(capsys):
    with pytest.raises(SystemExit):
        main(["simulate", "--help"])
    out = capsys.readouterr().out
    assert "simulate [-h] {A1,A2,B,track} [options]" in out
    assert "--replay DIR RUN_ID" in out
    parser = __import__("ftsm_fast.__main__", fromlist=["build_parser"]).build_parser()
    for name, sub in parser.subcommands.items():
        for action in sub._actions:
            assert action.help, f"{name} {action.option_strings or action.dest} has no help"


def test_codegens_unknown_option_gets_its_usage_and_the_closest_option(capsys):
    from codegen.__main__ import main as codegen_main

    with pytest.raises(SystemExit) as info:
        codegen_main(["build", "--chek"])
    err = capsys.readouterr().err
    assert info.value.code == 2 and "usage: python -m codegen build" in err
    assert "did you mean --check?" in err


def test_a_long_first_use_says_it_is_compiling_and_a_quick_one_says_nothing(capsys):
    import time

    from ftsm_fast.core.progress import announced

    with announced("the slow thing", after=0.05):
        time.sleep(0.3)
    with announced("the quick thing", after=0.5):
        pass
    with announced("the FMU", after=0.05, cached=False):
        time.sleep(0.3)
    err = capsys.readouterr().err
    assert "compiling the slow thing (first use, cached afterwards)" in err
    assert "… the slow thing:" in err and "quick" not in err
    assert "compiling the FMU…" in err


def test_json_on_stdout_is_utf8_text_and_counts_are_in_their_number(capsys):
    from ftsm_fast.__main__ import main as ftsm_main
    from ftsm_fast.core.outputs import plural

    assert ftsm_main(["simulate", "A1", "--duration", "0.05"]) == 0
    out = capsys.readouterr().out
    assert "σ" in out and "\\u03c3" not in out
    assert (plural(1, "torque"), plural(2, "torque"), plural(1, "joint")) == \
        ("1 torque", "2 torques", "1 joint")


def test_gains_are_spelled_one_way_on_simulate_and_deploy(tmp_path, capsys):
    """--gains FILE (a gains file) and --gain NAME=VALUE (one gain, repeatable, over the file's)
    on both commands: the same file and the same override give the same gains."""
    import json

    from ftsm_fast.__main__ import parse
    from ftsm_fast.sim.commands import gain_options

    gains = tmp_path / "g.toml"
    gains.write_text("[gains.step_implicit]\neps1 = 6.0\nk2 = 0.5\n")
    for argv in (["simulate", "A1", "--gains", str(gains), "--gain", "k2=0.3"],
                 ["deploy", "franka", "--lockstep", "--gains", str(gains), "--gain", "k2=0.3"]):
        assert gain_options(parse(argv)) == ("step_implicit", {"eps1": 6.0, "k2": 0.3}), argv
    assert main(["simulate", "A1", "--duration", "0.05", "--gain", "k2=0.3"]) == 0
    assert json.loads(capsys.readouterr().out)["settings"]["gains"]["k2"] == 0.3
    assert main(["simulate", "A1", "--duration", "0.05", "--gain", "k2=0.3", "--gain",
                 "k2=0.4"]) == 2
    assert "--gain: k2 given more than once" in capsys.readouterr().err
