"""fa-marl: follow-ahead robot navigation benchmark.

Importing the package registers ``fa_marl/FollowAhead-v0`` with PettingZoo (parallel and
AEC) and ``fa_marl/FollowAheadRobot-v0`` with Gymnasium.
"""

from fa_marl.config import EnvConfig, ScenarioConfig
from fa_marl.envs import register_envs

__version__ = "0.1.0"

register_envs()

__all__ = ["EnvConfig", "ScenarioConfig", "__version__"]
