"""brickgrasp from Python: the workcell's reach and grasp tasks as Gymnasium environments.

The worlds are the crate's own (Rust, Rapier physics), reached through the extension
module ``brickgrasp._brickgrasp``; the classes here only speak Gymnasium's API.

>>> import gymnasium as gym, brickgrasp
>>> env = gym.make("brickgrasp/Reach-v0")            # or brickgrasp.ReachEnv()
>>> obs, info = env.reset(seed=1)
>>> obs, reward, terminated, truncated, info = env.step(env.action_space.sample())

Ids: ``brickgrasp/Reach-v0`` (``ReachEnv``; ``gym.make_vec`` gives ``VecReachEnv``) and
``brickgrasp/ReachGoal-v0`` (``ReachGoalEnv``, dict observations for HER) and
``brickgrasp/Grasp-v0`` (``GraspEnv``, the whole pick; ``gym.make_vec``: ``VecGraspEnv``).
"""

from gymnasium.envs.registration import register as _register, registry as _registry

from ._brickgrasp import UNSTABLE_REWARD, __version__
from .envs import GraspEnv, ReachEnv, ReachGoalEnv
from .vector import VecGraspEnv, VecReachEnv

__all__ = [
    "UNSTABLE_REWARD",
    "GraspEnv",
    "ReachEnv",
    "ReachGoalEnv",
    "VecGraspEnv",
    "VecReachEnv",
    "__version__",
]

# The env ends its own episodes at task.max_steps (truncated), so no TimeLimit wrapper.
if "brickgrasp/Reach-v0" not in _registry:
    _register(
        id="brickgrasp/Reach-v0",
        entry_point="brickgrasp.envs:ReachEnv",
        vector_entry_point="brickgrasp.vector:VecReachEnv",
    )
if "brickgrasp/ReachGoal-v0" not in _registry:
    _register(id="brickgrasp/ReachGoal-v0", entry_point="brickgrasp.envs:ReachGoalEnv")
if "brickgrasp/Grasp-v0" not in _registry:
    _register(
        id="brickgrasp/Grasp-v0",
        entry_point="brickgrasp.envs:GraspEnv",
        vector_entry_point="brickgrasp.vector:VecGraspEnv",
    )
