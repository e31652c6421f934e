"""The navigation world from Python: Gymnasium environments and a batched vector environment,
stepped by the same Rust code the agent trains on.

Importing the package registers the environment ids (``navrl/Town02-v0`` and others, see
``navworld.IDS``) with Gymnasium.
"""

from ._core import eval_seed, test_salt, view_hash
from .env import ENV_KWARGS, OUTCOMES, NavEnv, make_world
from .vector import NavVectorEnv
from .evaluate import evaluate
from .registration import IDS, register_all

register_all()

__all__ = [
    "NavEnv",
    "NavVectorEnv",
    "evaluate",
    "make_world",
    "eval_seed",
    "test_salt",
    "view_hash",
    "ENV_KWARGS",
    "OUTCOMES",
    "IDS",
]
