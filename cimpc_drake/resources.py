"""Locating the data files shipped with the package (models, references)."""

from __future__ import annotations

from pathlib import Path


def models_dir() -> Path:
    """The folder holding the robot/terrain model files.

    Installed, it is the data package ``cimpc_drake.models`` (the repository's
    top-level ``models/`` folder, mapped there by ``pyproject.toml``); in a
    source checkout without installation it is ``<repo>/models``.
    """
    try:
        import cimpc_drake.models as _m  # installed wheel or editable mapping

        for p in getattr(_m, "__path__", []):
            if Path(p).is_dir():
                return Path(p)
    except ImportError:
        pass
    repo = Path(__file__).resolve().parent.parent / "models"
    if repo.is_dir():
        return repo
    raise FileNotFoundError("cimpc_drake model folder not found (package data missing?)")


def model_path(name: str) -> Path:
    """Absolute path of the model file ``name`` (e.g. ``"hopper.urdf"``)."""
    if not isinstance(name, str) or not name:
        raise ValueError(f"name must be a non-empty file name, got {name!r}")
    path = models_dir() / name
    if not path.is_file():
        raise ValueError(f"name: no model file {name!r} in {models_dir()}")
    return path
