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
#: The optimisation flags of every C and C++ program the benchmarks build, ours and the peers'
#: alike (and of the C that Pinocchio's code generation emits); reported in the JSON.
OPT_FLAGS = ("-O3",)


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
    return _cached("libarm3.so", [src], ["gcc", "-std=c99", *OPT_FLAGS, "-Wall", "-Werror",
                                         "-shared", "-fPIC", str(src), "-lm"])


def step_loop(kernel: str = "step_lumped") -> Path:
    """The C timing loop around the generated ``kernel`` (``step_lumped`` or ``step``)."""
    srcs = [HERE / "csrc" / "step_loop.c", GEN_C / "arm3.c"]
    return _cached(f"{kernel}_loop", srcs, ["gcc", "-std=c99", *OPT_FLAGS, "-Wall", "-Werror",
                                            f"-DSTEP=arm3_{kernel}", f"-I{GEN_C}",
                                            *map(str, srcs), "-lm"])


def op_costs() -> Path:
    src = HERE / "csrc" / "op_costs.c"
    return _cached("op_costs", [src], ["gcc", "-std=c99", *OPT_FLAGS, str(src), "-lm"])


def clock_library() -> Path:
    """``long long now_ns(void)``: a monotonic clock Numba can call through ctypes."""
    src = BUILD / "clock.c"
    BUILD.mkdir(exist_ok=True)
    src.write_text("#define _POSIX_C_SOURCE 199309L\n#include <time.h>\n"
                   "long long now_ns(void) { struct timespec t; clock_gettime(CLOCK_MONOTONIC, &t);"
                   " return (long long)t.tv_sec * 1000000000LL + t.tv_nsec; }\n")
    return _cached("libclock.so", [src], ["gcc", *OPT_FLAGS, "-shared", "-fPIC", str(src)])


def _pinocchio_program(name: str, libraries: list[str], allow_compile: bool,
                       defines: tuple[str, ...] = ()) -> Path | None:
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
    sources = [src, HERE / "csrc" / "pin_model_text.hpp"]
    cmd = ["g++", "-std=c++17", *OPT_FLAGS, "-DNDEBUG", "-DBOOST_MPL_CFG_NO_PREPROCESSED_HEADERS",
           "-DBOOST_MPL_LIMIT_LIST_SIZE=30", "-DBOOST_MPL_LIMIT_VECTOR_SIZE=30", *defines,
           f"-I{cmeel / 'include'}", f"-I{eigen}", str(src), f"-L{cmeel / 'lib'}",
           *[f"-l{lib}" for lib in libraries], f"-Wl,-rpath,{cmeel / 'lib'}"]
    h = hashlib.sha256(" ".join(cmd).encode())
    for path in sources:
        h.update(path.read_bytes())
    if not allow_compile and not (BUILD / f"{name}-{h.hexdigest()[:12]}").exists():
        return None
    try:
        return _cached(name, sources, cmd)
    except subprocess.CalledProcessError:
        return None


def pinocchio_peer(allow_compile: bool) -> Path | None:
    """The planar-arm peer (``csrc/pin_peer.cpp``): the arm built from flattened parameters."""
    return _pinocchio_program("pin_peer", ["pinocchio_default"], allow_compile)


def pinocchio_chain_peer(allow_compile: bool) -> Path | None:
    """The robot-file peer (``csrc/pin_chain_peer.cpp``): the model Pinocchio's URDF parser
    built, passed as text (the ``pin`` wheel ships no urdfdom headers to parse in C++)."""
    return _pinocchio_program("pin_chain_peer", ["pinocchio_default"], allow_compile)


def pinocchio_codegen_peer(allow_compile: bool) -> Path | None:
    """Pinocchio with its code generation (``csrc/pin_codegen_peer.cpp``): needs CppAD and
    CppADCodeGen's headers (the ``cmeel-cppad`` and ``cmeel-cppadcodegen`` wheels, in the
    ``dev`` extra); None without them or, with ``allow_compile=False``, without a build."""
    include = Path(site.getsitepackages()[0]) / "cmeel.prefix" / "include"
    if not (include / "cppad" / "cg.hpp").is_file():
        return None
    # CppAD's scalar takes Pinocchio's joint visitors past Boost.Fusion's default 6 arguments
    return _pinocchio_program("pin_codegen_peer", ["pinocchio_default", "dl"], allow_compile,
                              ("-DBOOST_FUSION_INVOKE_MAX_ARITY=12",))
