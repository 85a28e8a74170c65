"""Energy models behind one interface: `Conv1DEnergyModel`, `RampModel`, `SimulatorModel`; `load_model`."""

from __future__ import annotations

from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING

from joulepath.errors import ModelFileError
from joulepath.models.base import EnergyModel, EnergyPrediction
from joulepath.models.check import check_energy_model
from joulepath.models.conv1d import Conv1DEnergyModel
from joulepath.models.ramp import InclinationHeuristic, RampModel
from joulepath.models.sim import SimulatorModel

if TYPE_CHECKING:
    from joulepath.rover import RoverSpec

SHIPPED = {"conv1d": "conv1d.ckpt", "conv1d+": "conv1d-plus.ckpt", "ramp": "ramp.json", "conv1d-paper": "conv1d.ckpt"}
"""Shipped model names → files in ``joulepath/models/shipped/``. ``conv1d-paper`` is the paper's MET-only Conv1D
(the Table I reproduction's model); today ``conv1d`` is the same file, until a generalist trained on the broad
mixture takes the ``conv1d`` name (issue 12), when ``conv1d-paper`` keeps the MET-only file."""
MODEL_NAMES = (*SHIPPED, "sim")

__all__ = ["MODEL_NAMES", "SHIPPED", "Conv1DEnergyModel", "EnergyModel", "EnergyPrediction", "InclinationHeuristic",
           "RampModel", "SimulatorModel", "check_energy_model", "load_model", "load_models", "shipped_path"]


def shipped_path(name: str) -> Path:
    """Path of a shipped model's file (which may not exist yet)."""
    return Path(str(resources.files("joulepath.models").joinpath("shipped", SHIPPED[name])))


def load_model(name_or_path: str | Path, spec: RoverSpec | None = None) -> EnergyModel:
    """A ready model from a shipped name (``conv1d``, ``conv1d+``, ``conv1d-paper``, ``ramp``, ``sim``) or a
    ``.ckpt``/``.json`` path.

    Raises
    ------
    ModelFileError
        Unknown name, missing or corrupt file, a file made for another rover spec, or a shipped model that is
        not installed.
    """
    key = str(name_or_path)
    if key == "sim":
        return SimulatorModel(spec=spec)
    if key in SHIPPED:
        path = shipped_path(key)
        if not path.is_file():
            raise ModelFileError(
                f"shipped model {key!r} is not installed ({path} is missing); train one with `joulepath train` "
                "(or `joulepath fit-ramp`) and pass its path")
    else:
        path = Path(key)
    if path.suffix == ".json":
        return RampModel.load(path, spec=spec)
    if path.suffix in (".ckpt", ".pt", ".pth"):
        from joulepath.models.ensemble import load_checkpoint_model

        return load_checkpoint_model(path, spec=spec)  # Conv1D, or a Conv1D ensemble / heteroscedastic head
    if not path.exists():
        raise ModelFileError(f"{key}: no such model file, and not one of the model names {', '.join(MODEL_NAMES)}")
    raise ModelFileError(f"{path}: unknown model file type {path.suffix!r} (expected .ckpt or .json)")


def load_models(names_or_paths: list[str] | list[str | Path]) -> dict[str, EnergyModel]:
    """``load_model`` of each, keyed by a unique label: the model name, or a file's stem (``ck``, ``ck#2``)."""
    from joulepath.models.data import unique_names

    keys = [str(m) for m in names_or_paths]
    labels = unique_names([k if k in MODEL_NAMES else Path(k).stem for k in keys])
    return {label: load_model(k) for label, k in zip(labels, keys, strict=True)}
