"""armcal.sim: probing the true arm (plans, IK, static equilibrium, encoders) and datasets.

Public API::

    simulate_scenario(scenario, seed=None, workers=None, progress=False) -> SimResult
    build_world(scenario, seed=None) -> World | ChainWorld   # the drawn true arm, encoders,
                                                     # artifacts (ChainWorld: an arm file)
    TrueArm(world).tip(joints_true, force=None)      # true probe centres for any joints
    true_tips(scenario, seed, measured_joints)       # same, from encoder readings
    write_dataset(path, result) / read_dataset(path) -> Dataset
    truth_dict(world)                                # TRUTH.json content
"""

from .arms import build_world, simulate_scenario
from .chain.world import ChainWorld
from .dataset import Dataset, dataset_bytes, read_dataset, write_dataset
from .probing import SimResult, TouchRecord, touch_tasks
from .truearm import TrueArm, true_tips
from .truth import truth_dict
from .world import World

__all__ = [
    "ChainWorld",
    "Dataset",
    "SimResult",
    "TouchRecord",
    "TrueArm",
    "World",
    "build_world",
    "dataset_bytes",
    "read_dataset",
    "simulate_scenario",
    "touch_tasks",
    "true_tips",
    "truth_dict",
    "write_dataset",
]
