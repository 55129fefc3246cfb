"""The safety envelope's airspace from the town's solids (:mod:`sim.world.solids`)."""

from __future__ import annotations

import numpy as np

from controllers.safety import Airspace

from .layout import Town
from .solids import Obstacles


def airspace_of_town(town: Town, obstacles: Obstacles | None = None) -> Airspace:
    """The ground extent, the buildings and every other static solid as the flight stack's plain arrays.

    Parameters
    ----------
    town : Town
        Gives the ground's half extent.
    obstacles : Obstacles, optional
        The solids (default :meth:`Obstacles.of_town`).

    Returns
    -------
    Airspace
        Buildings as footprints and roof heights, the roof slab included (the
        solids' boxes); trunks, canopies, parked cars and street furniture as
        discs: each solid's horizontal bounding circle and its top, m.
    """
    ob = obstacles if obstacles is not None else Obstacles.of_town(town)
    h = float(town.half_extent)
    nb = len(ob.boxes)
    is_building = np.array([k == "building" for k in ob.kinds], bool) & (np.arange(len(ob)) < nb)
    b = ob.boxes[is_building[:nb]]
    footprints = np.column_stack([b[:, 0] - b[:, 3], b[:, 0] + b[:, 3], b[:, 1] - b[:, 4], b[:, 1] + b[:, 4]])
    roofs = b[:, 2] + b[:, 5]
    others = ~is_building
    discs = np.column_stack([ob.centres_xy(), ob.footprint_radius(), ob.z_range()[:, 1]])[others]
    return Airspace(bounds=np.array([-h, h, -h, h]), footprints=footprints.reshape(-1, 4), roofs=roofs,
                    discs=discs.reshape(-1, 4))
