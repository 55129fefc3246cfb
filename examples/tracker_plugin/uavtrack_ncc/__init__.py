"""An example uavtrack tracker plugin: normalised cross-correlation template matching."""

from .tracker import NCCParams, NCCTracker

__all__ = ["NCCParams", "NCCTracker"]
