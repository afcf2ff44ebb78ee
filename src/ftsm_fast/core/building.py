"""One way from a robot description to a built model: :func:`ensure_built`.

Every route that starts from a description (the FMU, deployment with a passive joint, the
identification's structure and identified models) goes through it. The build runs in a child
process (``python -m codegen build``): the runtime imports neither the generator nor SymPy, and
a build that fails reports the generator's own error.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from ftsm_fast.core.loader import Model, load_model
from ftsm_fast.core.progress import announced
from ftsm_fast.core.validation import SpecError

#: The suffixes of a description file (a DH table is a robot TOML).
DESCRIPTIONS = (".toml", ".urdf")
#: The line of the generator's summary that names the model folder it built or found current.
FOLDER_LINE = "model folder: "


def ensure_built(description: str | Path, root: str | Path | None = None, *,
                 name: str | None = None, tip: str | None = None,
                 replace: bool = False) -> Model:
    """The model built from ``description``, built first when it is not current.

    Parameters
    ----------
    description : str or Path
        A model folder (``ROOT/<name>`` holding a ``manifest.json``: loaded as it is), a
        built-in name, or a planar/robot TOML, a URDF or a DH table.
    root : str or Path, optional
        The output root (``python -m codegen build --out``). Default: the generator's (a
        built-in model's committed folder, ``./models`` for a user's description).
    name, tip : str, optional
        A URDF's model name and tip link (``build --name``, ``--tip``).
    replace : bool
        Allow replacing a model of the same name built from another description.

    Returns
    -------
    Model
        The loaded model. A model built earlier from the same files by the same generator
        (``build --if-stale``) is loaded without a build.

    Raises
    ------
    SpecError
        The description is invalid or the generator is missing (``pip install
        ftsm-fast[codegen]``): the generator's message.
    """
    path = Path(description)
    if (path / "manifest.json").is_file():
        return load_model(path)
    if root is None and path.suffix not in DESCRIPTIONS:
        return load_model(description)  # a built-in model (or the loader's error)
    cmd = [sys.executable, "-m", "codegen", "build", "--model", str(description), "--if-stale"]
    cmd += ["--out", str(root)] if root is not None else []
    cmd += ["--name", name] if name is not None else []
    cmd += ["--tip", tip] if tip is not None else []
    cmd += ["--replace"] if replace else []
    with announced(f"the model of {description} (python -m codegen build)", cached=True):
        proc = subprocess.run(cmd, capture_output=True, text=True,
                              env=dict(os.environ, PYTHONUNBUFFERED="1"))
    lines = [line for line in proc.stdout.splitlines() if line.startswith(FOLDER_LINE)]
    if proc.returncode != 0 or not lines:
        error = [line for line in proc.stderr.splitlines() if line.strip()]
        if "No module named codegen" in proc.stderr or "No module named 'sympy'" in proc.stderr:
            raise SpecError(f"building {description} needs the generator:"
                            f" pip install ftsm-fast[codegen] ({error[-1] if error else ''})")
        last = error[-1] if error else f"the generator exited with {proc.returncode}"
        # the generator's own error (a SpecError it printed) as it said it; anything else with
        # what was being built
        raise SpecError(last.removeprefix("error: ") if last.startswith("error: ") else
                        f"building {description} failed: {last}")
    return load_model(Path(lines[-1].removeprefix(FOLDER_LINE)))
