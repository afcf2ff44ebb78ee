"""A generated model folder and its manifest, verified: the one contract between the generator
and the runtime. Every file the manifest lists exists as a regular file inside the folder with
its SHA-256; the bytes returned are the bytes checked. Imports nothing of the project but
:mod:`ftsm_fast.core.validation`.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
from collections.abc import Mapping
from importlib import resources
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from ftsm_fast.core.validation import SpecError


class ModelError(SpecError):
    """A generated model folder is missing, incomplete or does not match its manifest."""


def _builtin_root() -> Path:
    return Path(str(resources.files("ftsm_fast.generated")))


def builtin_models() -> list[str]:
    """Names of the models shipped in the package."""
    root = _builtin_root()
    return sorted(p.parent.name for p in root.glob("*/manifest.json"))


def model_folder(model: str | Path) -> tuple[Path, bool]:
    """(folder, built-in?) of a model given by built-in name or by folder path (a built-in
    model's own folder is the built-in model: one module name for its kernels, whichever way it
    is named, so Numba's cache of them serves both)."""
    if not isinstance(model, str | os.PathLike) or not str(model).strip():
        raise ModelError(f"model must be a built-in model's name or a model folder, got"
                         f" {model!r}")
    path = Path(model)
    if (path / "manifest.json").is_file():
        folder = path.resolve()
        return folder, folder == (_builtin_root() / folder.name).resolve()
    if str(model).isidentifier():
        folder = _builtin_root() / str(model)
        if (folder / "manifest.json").is_file():
            return folder, True
    where = (f"the folder {path} holds no manifest.json" if path.is_dir() else
             f"no folder {path}")
    if path.suffix in (".toml", ".urdf"):
        where += (f"; {path.name} is a description: build it first (python -m codegen build"
                  f" --model {path}) and load the folder it writes")
    raise ModelError(f"unknown model {str(model)!r}: not a built-in model (built in: "
                     f"{', '.join(builtin_models())}) and {where} (a model folder is"
                     " ROOT/<name>, written by 'python -m codegen build --out ROOT')")


def _listed_file(folder: Path, rel: object) -> Path:
    """A manifest entry as a regular file inside the folder, or a ModelError."""
    if not isinstance(rel, str) or not rel or Path(rel).is_absolute() or ".." in Path(rel).parts:
        raise ModelError(f"{folder}/manifest.json: file entry {str(rel)[:80]!r} is not a path"
                         " inside the model folder")
    path = folder / rel
    if path.is_symlink() or not path.is_file():
        raise ModelError(f"{folder}: {rel} missing or not matching the manifest (not a regular"
                         " file); rebuild the model with 'python -m codegen build'")
    return path


def read_verified(folder: Path, manifest: dict, rel: str) -> bytes:
    """The bytes of a model file, checked against the manifest's SHA-256 (the bytes returned are
    the bytes checked: nothing can change them between the check and their use)."""
    digest = manifest["files"].get(rel)
    if digest is None:
        raise ModelError(f"{folder}/manifest.json lists no {rel}; rebuild the model with"
                         " 'python -m codegen build'")
    data = _listed_file(folder, rel).read_bytes()
    if hashlib.sha256(data).hexdigest() != digest:
        raise ModelError(f"{folder}: {rel} missing or not matching the manifest (an interrupted"
                         " build or an edited file); rebuild the model with"
                         f" 'python -m codegen build --model {manifest.get('source', '?')}'")
    return data


def read_manifest(folder: Path) -> dict[str, Any]:
    """The verified manifest of a model folder: every file it lists, and at least every file the
    loader uses (kernels.py, each kernel's .casadi), exists as a regular file with its hash."""
    path = folder / "manifest.json"
    try:
        manifest = json.loads(path.read_text(encoding="utf-8"))
        files, kernels = manifest["files"], manifest["kernels"]
        if not isinstance(files, dict) or not isinstance(kernels, dict):
            raise TypeError("files and kernels must be tables")
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ModelError(f"{path}: not a readable build manifest ({exc}); rebuild the model with"
                         " 'python -m codegen build'") from None
    needed = ["kernels.py", *(f"{k}.casadi" for k in kernels)]
    missing = [rel for rel in needed if rel not in files]
    if missing:
        raise ModelError(f"{path} lists no {', '.join(missing[:3])}; rebuild the model with"
                         " 'python -m codegen build'")
    for rel in files:
        _verify_once(folder, manifest, rel)
    return manifest


#: Files this process has hashed: path → (inode, size, mtime, digest). A model is loaded once per
#: run, batch and campaign task; hashing its ~2 MB again each time was half of a short batch's
#: fixed cost. A file whose inode, size or modification time changed is hashed again.
_VERIFIED: dict[str, tuple[int, int, int, str]] = {}


def _verify_once(folder: Path, manifest: dict, rel: str) -> None:
    """:func:`read_verified` of ``rel`` unless this process verified the same file already."""
    path = _listed_file(folder, rel)
    st = path.stat()
    key, seen = str(path), (st.st_ino, st.st_size, st.st_mtime_ns, manifest["files"].get(rel))
    if _VERIFIED.get(key) == seen:
        return
    read_verified(folder, manifest, rel)
    _VERIFIED[key] = seen


def cache_folder(folder: Path) -> Path:
    """A writable folder for what is compiled from the model folder ``folder`` on first use
    (bytecode, extensions): its ``__pycache__``, else the user's cache folder, else a fresh
    temporary folder. Names put there carry the hash of what they were compiled from."""
    for candidate in (folder / "__pycache__",
                      Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache"))
                      / "ftsm_fast"):
        try:
            candidate.mkdir(parents=True, exist_ok=True)
            tempfile.TemporaryFile(dir=candidate).close()
            return candidate
        except OSError:
            continue
    return Path(tempfile.mkdtemp(prefix="ftsm-fast-cache-"))


class BuiltModel(Protocol):
    """What the gains, the py_call step and the controller object read of a loaded model
    (:class:`ftsm_fast.core.loader.Model` is one): they take it through this interface, so the
    loader, which makes them, is the only module above them (no import circle)."""

    name: str
    folder: Path
    manifest: dict
    m: int
    active: tuple[int, ...]
    params: np.ndarray

    controllers: Mapping[str, Any]  # (a Controllers: the registry's typed view)

    def arguments(self, kernel: str) -> list: ...

    def lumped_twin(self, kernel: str) -> str: ...

    def joint_summary(self) -> str: ...
