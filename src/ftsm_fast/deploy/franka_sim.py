"""A ``franka-sim`` server on loopback for ``deploy franka --sim``: started, waited for, stopped.

``franka-sim`` (PyPI, Apache-2.0) is a MuJoCo simulation of a Franka FR3 that speaks the robot's
own network protocol (FCI v10), so the client code that runs against it runs against the robot.
Three facts shape this module, each measured against franka-sim 1.1.7 and pylibfranka 0.21.3:

* franka-sim pins ``numpy==1.26.4`` and ``mujoco<3.3``; this project needs NumPy 2 (CVXPY) and
  MuJoCo 4. The server is another process anyway (the robot, simulated), so it runs in a virtual
  environment of its own: ``$FRANKA_SIM_PYTHON``, or one made once in the user's cache folder
  (:func:`server_python`, about 20 s with the package registry reachable).
* libfranka always connects to TCP port 1337 (no port argument), so two servers on one machine
  need two addresses: :func:`free_address` takes the first loopback address (127.0.0.1,
  127.0.0.2, …) whose port 1337 is free, and the server binds only that address.
* ``franka-sim-check`` accepts a RobotState datagram only from the address it connected to, but
  the server sends its datagrams from an unbound socket (source 127.0.0.1 on loopback): the check
  fails for a server on any other loopback address. Readiness is therefore the client's own
  handshake, retried (:func:`ftsm_fast.deploy.franka.connect`).

The server gets the meshless FR3 MJCF the package ships (``robots/fr3.xml``: the menagerie's
``franka_fr3/fr3.xml`` without meshes; offline, franka-sim would otherwise download it) through
``FR3_MJCF``, enforces the FCI's communication constraints and motion limits as the robot does,
and ends by itself when its parent process is gone or its lifetime is over.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import venv
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from ftsm_fast.core.progress import announced

#: The franka-sim release this module was measured against (a pin: its limits and quirks above).
FRANKA_SIM = "franka-sim==1.1.7"
#: libfranka's command port (research_interface::robot::kCommandPort); a client cannot change it.
COMMAND_PORT = 1337
#: The meshless FR3 MuJoCo model the server simulates (override: ``$FR3_MJCF``).
FR3_MJCF = Path(__file__).resolve().parents[1] / "robots" / "fr3.xml"

#: The server process: franka-sim's own server on one address, the protocol's limits enforced, and
#: a watchdog that ends it when the process that started it is gone or its lifetime is over.
SERVE = r"""
import os, sys, threading, time
host, lifetime, parent = sys.argv[1], float(sys.argv[2]), int(sys.argv[3])
def watchdog():
    end = time.monotonic() + lifetime
    while os.getppid() == parent and time.monotonic() < end:
        time.sleep(0.2)
    os._exit(0)
threading.Thread(target=watchdog, daemon=True).start()
from franka_sim import FrankaSimServer
server = FrankaSimServer(host=host, enable_gripper=False, enforce_comm_constraints=True,
                         enforce_motion_limits=True)
print("franka-sim serving on", host, flush=True)
try:
    server.start()
finally:
    server.stop()
"""


class SimulatorError(RuntimeError):
    """The simulation server cannot be provided or started here; the message says why."""


def _cache_folder() -> Path:
    return Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "ftsm_fast"


def server_python() -> Path:
    """The Python interpreter that runs franka-sim: ``$FRANKA_SIM_PYTHON`` if set, else the one of
    a virtual environment in the user's cache folder, made (with :data:`FRANKA_SIM` installed by
    pip) on first use."""
    given = os.environ.get("FRANKA_SIM_PYTHON")
    if given:
        if not Path(given).is_file():
            raise SimulatorError(f"FRANKA_SIM_PYTHON = {given!r} is not a file (the Python"
                                 " interpreter of an environment with franka-sim installed)")
        return Path(given)
    folder = _cache_folder() / FRANKA_SIM.replace("==", "-")
    python = folder / "bin" / "python"
    ready = folder / ".installed"
    if ready.is_file():
        return python
    with announced(f"a virtual environment for {FRANKA_SIM} in {folder}", after=0.0,
                   cached=True):
        venv.EnvBuilder(with_pip=True, clear=True).create(folder)
        proc = subprocess.run([str(python), "-m", "pip", "install", "-q", FRANKA_SIM],
                              capture_output=True, text=True)
    if proc.returncode != 0:
        raise SimulatorError(f"installing {FRANKA_SIM} into {folder} failed (pip needs the"
                             " package registry; or set FRANKA_SIM_PYTHON to an interpreter"
                             f" that has it):\n{proc.stderr[-2000:]}")
    ready.write_text(FRANKA_SIM + "\n")
    return python


def free_address() -> str:
    """The first loopback address 127.0.0.k (k = 1…254) whose TCP port 1337 can be bound."""
    for k in range(1, 255):
        address = f"127.0.0.{k}"
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
            try:
                probe.bind((address, COMMAND_PORT))
            except OSError:
                continue
        return address
    raise SimulatorError(f"TCP port {COMMAND_PORT} is taken on every loopback address"
                         " (another franka-sim bound to all interfaces?)")


def _stop(proc: subprocess.Popen, grace: float = 10.0) -> None:
    """SIGINT (franka-sim's own shutdown), then SIGKILL of its process group after ``grace`` s."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(grace)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


@contextmanager
def simulator(log: Path, lifetime: float) -> Iterator[tuple[str, subprocess.Popen]]:
    """Start a franka-sim server on a free loopback address, its output in ``log``; yield the
    address and the process; stop it, whatever happens. It ends by itself after ``lifetime`` s
    or when this process is gone."""
    python = server_python()
    address = free_address()
    model = Path(os.environ.get("FR3_MJCF") or FR3_MJCF)
    if not model.is_file():
        raise SimulatorError(f"FR3_MJCF = {str(model)!r}: no such MuJoCo model file")
    env = dict(os.environ, FR3_MJCF=str(model), PYTHONUNBUFFERED="1")
    log.parent.mkdir(parents=True, exist_ok=True)
    with open(log, "w") as out:
        proc = subprocess.Popen([str(python), "-c", SERVE, address, f"{lifetime:g}",
                                 str(os.getpid())], stdout=out, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL, env=env, start_new_session=True)
    try:
        yield address, proc
    finally:
        _stop(proc)


def wait_alive(proc: subprocess.Popen, log: Path) -> None:
    """Raise :class:`SimulatorError` with the end of ``log`` if the server process has ended."""
    if proc.poll() is not None:
        tail = log.read_text(errors="replace")[-2000:] if log.is_file() else ""
        raise SimulatorError(f"the franka-sim server ended (exit {proc.returncode}) before a"
                             f" client could connect; its log ({log}) ends:\n{tail}")

