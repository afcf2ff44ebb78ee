"""The ``first_use`` section: what a user waits for the first time a robot is used.

The 7-joint Panda is built fresh (``--quick``: the built-in model is copied instead, and the
build is not timed); then each command runs in a fresh process on its own copy of the built
folder with empty caches (Numba's, the user's cache folder, the folder's ``__pycache__``): the
first use ever, closed loop included. The same command run again in a fresh process gives the
warm figure. ``python -m benchmarks.first_use`` runs this section alone.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from ftsm_fast.core.manifest import model_folder

ROBOT = "panda"

#: Seconds the issue allows for each first use (``codegen build``, then the commands after it)
#: and for a warm process that loads the model and steps it once.
TARGETS_S = {"build": 30.0, "simulate": 10.0, "py_call": 5.0, "fmu": 10.0, "warm_load_step": 1.0,
             "warm_py_call": 1.0}

#: ``load_model`` and one step of the lumped law-44 step (Numba), nothing else.
_LOAD_STEP = (
    "import sys, numpy as np; from ftsm_fast import load_model; m = load_model(sys.argv[1]);"
    " k = m.kernels; a = m.arguments('step_lumped');"
    " v = [np.zeros(x['size'], dtype=np.int64 if x['kind'] == 'fault' else float)"
    " if x['kind'] != 'scalar' else 1e-3 for x in a];"
    " v[[x['name'] for x in a].index('lumped')] = m.lumped; k.step_lumped(*v)")
#: ``load_model`` and one step of the compiled C step through ``py_call``.
_PY_CALL = ("import sys; from ftsm_fast import load_model; s = load_model(sys.argv[1])"
            ".py_call('step'); s.run()")


def _simulate(model: str) -> list[str]:
    return [sys.executable, "-m", "ftsm_fast", "simulate", "track", "--model", model,
            "--duration", "0.1"]


def _commands(folder: Path) -> dict[str, list[str]]:
    py = sys.executable
    return {
        # the first robot of an install also compiles the closed loop, which every later one
        # reuses: measured alone, then after a run of the built-in arm3 on the same caches
        "simulate_first_install": _simulate(str(folder)),
        "simulate": _simulate(str(folder)),
        "py_call": [py, "-c", _PY_CALL, str(folder)],
        "fmu": [py, "-m", "codegen", "fmu", "--model", str(folder), "--out",
                str(folder.parent / "fmu")],
        "load_step": [py, "-c", _LOAD_STEP, str(folder)],
    }


def _timed(cmd: list[str], env: dict) -> float:
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                          text=True)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd[:4])} failed: {proc.stderr[-2000:]}")
    return wall


def first_use(quick: bool, progress=print) -> dict:
    """Seconds of the build (None with ``quick``) and of each command's first and second run
    on the 7-joint Panda, with the targets and which are met."""
    from benchmarks.robots import build_model

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        built = tmp / "built"
        if quick:
            progress(f"  first use: {ROBOT} (built-in model copied, not built)")
            shutil.copytree(model_folder(ROBOT)[0], built / ROBOT,
                            ignore=shutil.ignore_patterns("__pycache__"))
            build_s = None
        else:
            progress(f"  first use: a fresh build of {ROBOT}")
            build_s, _ = build_model(ROBOT, built)
        cold, warm = {}, {}
        for name in _commands(built / ROBOT):
            progress(f"  first use: {name} (empty caches, then again)")
            work = tmp / name
            shutil.copytree(built / ROBOT, work / ROBOT,
                            ignore=shutil.ignore_patterns("__pycache__"))
            env = dict(os.environ, NUMBA_CACHE_DIR=str(work / "numba"),
                       XDG_CACHE_HOME=str(work / "cache"))
            cmd = _commands(work / ROBOT)[name]
            if name == "simulate":
                _timed(_simulate("arm3"), env)
            cold[name] = _timed(cmd, env)
            warm[name] = _timed(cmd, env)
    measured = {"build": build_s, "simulate": cold["simulate"], "py_call": cold["py_call"],
                "fmu": cold["fmu"], "warm_load_step": warm["load_step"],
                "warm_py_call": warm["py_call"]}
    return {
        "robot": ROBOT, "cold_s": cold, "warm_s": warm, "build_s": build_s,
        "targets_s": TARGETS_S,
        "met": {k: None if v is None else v <= TARGETS_S[k] for k, v in measured.items()},
        "method": "each command in a fresh process on its own copy of the built folder, with"
                  " empty Numba and user caches (cold), then once more (warm); simulate is"
                  " 'simulate track --duration 0.1' after one of the built-in arm3 on the same"
                  " caches (the closed loop, compiled once per install, is then cached), and"
                  " simulate_first_install the same with nothing cached; py_call loads the"
                  " model and runs the compiled C step once, load_step loads the model and runs"
                  " the Numba step once; the fmu is compiled on every call",
    }


def build_parser() -> argparse.ArgumentParser:
    """The command line's parser."""
    parser = argparse.ArgumentParser(prog="python -m benchmarks.first_use",
                                     description=__doc__)
    parser.add_argument("--quick", action="store_true",
                        help="copy the built-in model instead of building it")
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    print(json.dumps(first_use(args.quick, progress=lambda m: print(m, file=sys.stderr)),
                     indent=1))
    return 0


if __name__ == "__main__":
    from ftsm_fast.cli import run as run_cli

    run_cli(main)
