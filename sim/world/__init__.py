"""The MuJoCo world: model, town layout, textures, trajectories and physical disturbances."""

from .model import SimulationDiverged, VehicleStruck, World
from .poses import place_behind_target

__all__ = ["SimulationDiverged", "VehicleStruck", "World", "place_behind_target"]
