"""Every robot description to a validated spec: an embedded name (``robots/<name>.toml``), a
planar-arm TOML (:mod:`ftsm_fast.describe.spec`), a robot TOML around a URDF or a URDF
(:mod:`ftsm_fast.describe.urdf`), a DH table (:mod:`ftsm_fast.describe.dh`). The generator reads
descriptions
through :func:`load_spec`; the runtime never does (it reads the built model's manifest).
"""

from __future__ import annotations

from pathlib import Path

from ftsm_fast.core.validation import SpecError, read_toml
from ftsm_fast.describe.dh import chain_from_dh
from ftsm_fast.describe.robot import RobotSpec
from ftsm_fast.describe.spec import spec_from_dict
from ftsm_fast.describe.urdf import chain_from_toml, load_urdf

ROBOTS_DIR = Path(__file__).resolve().parents[1] / "robots"


def embedded_models() -> list[str]:
    """Names of the embedded descriptions (``robots/*.toml``), sorted."""
    return sorted(p.stem for p in ROBOTS_DIR.glob("*.toml"))


def load_spec(model: str | Path = "arm3", *, name: str | None = None,
              tip: str | None = None) -> RobotSpec:
    """Load a robot description: an embedded name (``"arm3"``), a planar-arm or robot TOML, or a
    URDF (``name`` and ``tip`` apply to a URDF only; a robot TOML states them itself).

    Returns an :class:`ArmSpec` (planar TOML) or a :class:`~ftsm_fast.describe.chain.ChainSpec`.
    """
    if not isinstance(model, str | Path) or not str(model).strip():
        raise SpecError(f"model must be an embedded model's name, a .toml or a .urdf path,"
                        f" got {model!r}")
    path = Path(model)
    if path.suffix == ".urdf":
        return load_urdf(path, name=name, tip=tip)
    if name is not None or tip is not None:
        raise SpecError(f"{model}: name and tip are options of a URDF; a TOML states them"
                        " itself (fields 'name' and 'tip')")
    if path.suffix != ".toml":
        path = ROBOTS_DIR / f"{model}.toml"
        if not path.is_file():
            known = embedded_models()
            raise SpecError(f"unknown model '{model}' (embedded: {', '.join(known)};"
                            " or a .toml or .urdf path)")
    data = read_toml(path, "a robot description")
    if "urdf" in data:
        return chain_from_toml(data, path)
    if "dh" in data:
        return chain_from_dh(data, path)
    return spec_from_dict(data, str(path))
