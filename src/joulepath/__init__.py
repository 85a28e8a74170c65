"""joulepath: energy-optimal path planning for wheeled robots on rough, unstructured terrain.

The front door for Python users, one name per concept, in pipeline order::

    from joulepath import generate_terrain, load_model, Planner, verify_plan

    terrain = generate_terrain("met", size=20, seed=5)      # or load_terrain("survey.laz")
    planner = Planner(load_model("conv1d"), terrain)
    plan = planner.plan(start=(4, 4, 0), goal=(14, 10))      # a PlanResult: poses, primitives, energies [J]
    verify_plan(plan, terrain)                               # drives it in MuJoCo: plan.verification

Names are imported on first use (PEP 562), so ``import joulepath`` stays cheap and loads neither MuJoCo nor PyTorch.
"""

from __future__ import annotations

from importlib import import_module
from importlib.metadata import PackageNotFoundError, version
from typing import TYPE_CHECKING, Any

try:
    __version__ = version("joulepath")
except PackageNotFoundError:  # running from a source tree without installation
    __version__ = "0.0.0"

_API: dict[str, str] = {
    # terrain
    "HeightMap": "joulepath.terrain",
    "PointCloud": "joulepath.terrain",
    "Terrain": "joulepath.terrain",
    "load_terrain": "joulepath.terrain",
    "terrain_info": "joulepath.terrain",
    # rover and lattice
    "RoverSpec": "joulepath.rover",
    "default_spec": "joulepath.rover",
    "Lattice": "joulepath.lattice",
    # simulator and datasets
    "Simulator": "joulepath.sim",
    "collect": "joulepath.sim.collection",
    "read_dataset": "joulepath.dataset",
    # features and models
    "EdgeBatch": "joulepath.features.edges",
    "EnergyModel": "joulepath.models",
    "EnergyPrediction": "joulepath.models",
    "Conv1DEnergyModel": "joulepath.models",
    "RampModel": "joulepath.models",
    "SimulatorModel": "joulepath.models",
    "load_model": "joulepath.models",
    "check_energy_model": "joulepath.models",
    # planning
    "Planner": "joulepath.planning",
    "PlanResult": "joulepath.planning.result",
    "verify_plan": "joulepath.planning.verify",
    # evaluation
    "run_table2": "joulepath.evaluation.table2",
    "evaluate_table1": "joulepath.evaluation.table1",
}
_RENAMED = {"generate_terrain": ("joulepath.terrain.families", "generate")}

__all__ = [
    "Conv1DEnergyModel",
    "EdgeBatch",
    "EnergyModel",
    "EnergyPrediction",
    "HeightMap",
    "Lattice",
    "PlanResult",
    "Planner",
    "PointCloud",
    "RampModel",
    "RoverSpec",
    "Simulator",
    "SimulatorModel",
    "Terrain",
    "check_energy_model",
    "collect",
    "default_spec",
    "evaluate_table1",
    "generate_terrain",
    "load_model",
    "load_terrain",
    "read_dataset",
    "run_table2",
    "terrain_info",
    "verify_plan",
    "__version__",
]


def __getattr__(name: str) -> Any:
    if name in _API:
        value = getattr(import_module(_API[name]), name)
    elif name in _RENAMED:
        module, attr = _RENAMED[name]
        value = getattr(import_module(module), attr)
    else:
        raise AttributeError(f"module 'joulepath' has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return __all__


if TYPE_CHECKING:  # for type checkers and IDEs; at run time the names come from __getattr__
    from joulepath.dataset import read_dataset
    from joulepath.evaluation.table1 import evaluate_table1
    from joulepath.evaluation.table2 import run_table2
    from joulepath.features.edges import EdgeBatch
    from joulepath.lattice import Lattice
    from joulepath.models import (
        Conv1DEnergyModel,
        EnergyModel,
        EnergyPrediction,
        RampModel,
        SimulatorModel,
        check_energy_model,
        load_model,
    )
    from joulepath.planning import Planner
    from joulepath.planning.result import PlanResult
    from joulepath.planning.verify import verify_plan
    from joulepath.rover import RoverSpec, default_spec
    from joulepath.sim import Simulator
    from joulepath.sim.collection import collect
    from joulepath.terrain import HeightMap, PointCloud, Terrain, load_terrain, terrain_info
    from joulepath.terrain.families import generate as generate_terrain
