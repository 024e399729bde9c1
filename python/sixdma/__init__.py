"""sixdma: the 6DMA-ISAC base station's MDP, channel model, shield and flashed controller,
computed by the project's Rust core (``sixdma-core``), for Python RL libraries.

- :func:`parallel_env`: PettingZoo ``ParallelEnv`` (agents ``uav_0…uav_3``, ``beam``, ``sixdma``);
- :func:`gym_env`: Gymnasium ``Env`` for one centralised controller; :func:`vector_env` batches it;
- :func:`channel`, :func:`beams`: the ``sixdma channel`` / ``sixdma beams`` calculators;
- :class:`Controller`: exported weight blobs through the core's controller.
"""

from . import _core
from ._calc import Controller, beams, channel, write_random_weights
from ._env import (
    AGENTS,
    CONSTRAINT_NAMES,
    SixdmaGymEnv,
    SixdmaParallelEnv,
    SixdmaVectorEnv,
    gym_env,
    parallel_env,
    slot_info,
    vector_env,
    violations_by_name,
)

__all__ = [
    "AGENTS",
    "CONSTRAINT_NAMES",
    "Controller",
    "SixdmaGymEnv",
    "SixdmaParallelEnv",
    "SixdmaVectorEnv",
    "beams",
    "channel",
    "gym_env",
    "parallel_env",
    "slot_info",
    "vector_env",
    "violations_by_name",
    "write_random_weights",
]
