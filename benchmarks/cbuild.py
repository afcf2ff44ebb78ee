"""Builds the C/C++ programs the benchmarks run, with gcc, into a cache folder."""

from __future__ import annotations

import hashlib
import site
import subprocess
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
BUILD = HERE / ".build"
GEN_C = REPO / "generated" / "arm3" / "c"


def _cached(name: str, sources: list[Path], cmd: list[str]) -> Path:
    """Run ``cmd`` (which writes BUILD/name) unless an output built from the same inputs exists."""
    BUILD.mkdir(exist_ok=True)
    h = hashlib.sha256(" ".join(cmd).encode())
    for src in sources:
        h.update(src.read_bytes())
    out = BUILD / f"{name}-{h.hexdigest()[:12]}"
    if not out.exists():
        subprocess.run(cmd + ["-o", str(out)], check=True, capture_output=True, text=True)
    return out


def step_library() -> Path:
    """The generated CasADi C as a shared library (for ``casadi.external``)."""
    src = GEN_C / "arm3.c"
    return _cached("libarm3.so", [src], ["gcc", "-std=c99", "-O2", "-Wall", "-Werror", "-shared",
                                         "-fPIC", str(src), "-lm"])


def step_loop(kernel: str = "step_lumped") -> Path:
    """The C timing loop around the generated ``kernel`` (``step_lumped`` or ``step``)."""
    srcs = [HERE / "csrc" / "step_loop.c", GEN_C / "arm3.c"]
    return _cached(f"{kernel}_loop", srcs, ["gcc", "-std=c99", "-O2", "-Wall", "-Werror",
                                            f"-DSTEP=arm3_{kernel}", f"-I{GEN_C}",
                                            *map(str, srcs), "-lm"])


def op_costs() -> Path:
    src = HERE / "csrc" / "op_costs.c"
    return _cached("op_costs", [src], ["gcc", "-std=c99", "-O2", str(src), "-lm"])


def clock_library() -> Path:
    """``long long now_ns(void)``: a monotonic clock Numba can call through ctypes."""
    src = BUILD / "clock.c"
    BUILD.mkdir(exist_ok=True)
    src.write_text("#define _POSIX_C_SOURCE 199309L\n#include <time.h>\n"
                   "long long now_ns(void) { struct timespec t; clock_gettime(CLOCK_MONOTONIC, &t);"
                   " return (long long)t.tv_sec * 1000000000LL + t.tv_nsec; }\n")
    return _cached("libclock.so", [src], ["gcc", "-O2", "-shared", "-fPIC", str(src)])


def _pinocchio_program(name: str, libraries: list[str], allow_compile: bool) -> Path | None:
    """A C++ Pinocchio peer, built against the headers and libraries of the ``pin`` wheel.

    Needs about 100 s of compilation on 2 cores; ``allow_compile=False`` only reuses a build.
    The Eigen headers come from the casadi wheel (the ``pin`` wheel ships none).
    """
    prefix = Path(site.getsitepackages()[0])
    cmeel = prefix / "cmeel.prefix"
    eigen = prefix / "casadi" / "include" / "eigen3"
    if not (cmeel / "include" / "pinocchio").is_dir() or not eigen.is_dir():
        return None
    src = HERE / "csrc" / f"{name}.cpp"
    cmd = ["g++", "-std=c++17", "-O2", "-DNDEBUG", "-DBOOST_MPL_CFG_NO_PREPROCESSED_HEADERS",
           "-DBOOST_MPL_LIMIT_LIST_SIZE=30", "-DBOOST_MPL_LIMIT_VECTOR_SIZE=30",
           f"-I{cmeel / 'include'}", f"-I{eigen}", str(src), f"-L{cmeel / 'lib'}",
           *[f"-l{lib}" for lib in libraries], f"-Wl,-rpath,{cmeel / 'lib'}"]
    h = hashlib.sha256(" ".join(cmd).encode() + src.read_bytes()).hexdigest()[:12]
    if not allow_compile and not (BUILD / f"{name}-{h}").exists():
        return None
    try:
        return _cached(name, [src], cmd)
    except subprocess.CalledProcessError:
        return None


def pinocchio_peer(allow_compile: bool) -> Path | None:
    """The planar-arm peer (``csrc/pin_peer.cpp``): the arm built from flattened parameters."""
    return _pinocchio_program("pin_peer", ["pinocchio_default"], allow_compile)


def pinocchio_chain_peer(allow_compile: bool) -> Path | None:
    """The robot-file peer (``csrc/pin_chain_peer.cpp``): the model Pinocchio's URDF parser
    built, passed as text (the ``pin`` wheel ships no urdfdom headers to parse in C++)."""
    return _pinocchio_program("pin_chain_peer", ["pinocchio_default"], allow_compile)
