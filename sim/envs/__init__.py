"""Gymnasium environments on the simulated world (the ``gym`` extra: ``pip install -e ".[gym]"``).

Importing this package registers ``uavtrack/ActiveTracking-v0``. Gymnasium 1.x
no longer loads third-party registrations from package entry points, so either
import it first, or name it in the id, which imports it::

    import gymnasium
    env = gymnasium.make("sim.envs:uavtrack/ActiveTracking-v0", scene="chase_car")
"""

from __future__ import annotations

try:
    import gymnasium
except ImportError as exc:  # an optional extra
    raise ImportError('sim.envs needs gymnasium: pip install -e ".[gym]"') from exc

from .active_tracking import ActiveTrackingEnv
from .flight_stack_policy import FlightStackPolicy

ENV_ID = "uavtrack/ActiveTracking-v0"

__all__ = ["ENV_ID", "ActiveTrackingEnv", "FlightStackPolicy", "register_envs"]


def register_envs() -> None:
    """Register :data:`ENV_ID` with Gymnasium (done on import; calling it again does nothing)."""
    if ENV_ID not in gymnasium.registry:
        gymnasium.register(id=ENV_ID, entry_point="sim.envs.active_tracking:ActiveTrackingEnv")


register_envs()
