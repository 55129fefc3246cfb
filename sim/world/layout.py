"""The town: road grid, buildings, trees, parked and moving distractors, all from the scene seed."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from scenes.config import GROUND_MARGIN_M, EnvironmentConfig  # noqa: F401  (GROUND_MARGIN_M: re-exported)
SIDEWALK_M = 2.0  # sidewalk width beyond the kerb, m


@dataclass(frozen=True)
class Building:
    center: tuple[float, float]  # m
    size: tuple[float, float, float]  # full extents x, y, z, m
    palette: int  # facade texture index


@dataclass(frozen=True)
class Tree:
    center: tuple[float, float]  # m
    trunk_height: float  # m
    canopy_radius: float  # m


@dataclass(frozen=True)
class ParkedCar:
    center: tuple[float, float]  # m
    yaw: float  # rad
    color: tuple[float, float, float]
    style: int = 0  # body style index (sim.world.models.CAR_STYLES)


PROP_KINDS = ("lamp", "sign", "bench", "bin", "bus_stop")


@dataclass(frozen=True)
class Prop:
    """A piece of street furniture standing on the sidewalk."""

    kind: str  # one of PROP_KINDS
    center: tuple[float, float]  # m
    yaw: float  # rad; +x of the prop faces the road


@dataclass
class Town:
    """Static layout and the road network graph."""

    road_lines: np.ndarray  # (N+1,) centre-line coordinates of the grid, m (same along x and y)
    road_width: float  # m
    half_extent: float  # ground half side, m
    buildings: list[Building] = field(default_factory=list)
    trees: list[Tree] = field(default_factory=list)
    parked_cars: list[ParkedCar] = field(default_factory=list)
    props: list[Prop] = field(default_factory=list)

    @property
    def sidewalk_width(self) -> float:
        """Sidewalk width beyond each kerb, m."""
        return SIDEWALK_M

    def neighbours(self, node: tuple[int, int]) -> list[tuple[int, int]]:
        """Grid intersections connected to ``node`` by a road."""
        n = len(self.road_lines)
        i, j = node
        return [(a, b) for a, b in ((i + 1, j), (i - 1, j), (i, j + 1), (i, j - 1)) if 0 <= a < n and 0 <= b < n]

    def node_xy(self, node: tuple[int, int]) -> np.ndarray:
        return np.array([self.road_lines[node[0]], self.road_lines[node[1]]], float)

    def random_walk(self, rng: np.random.Generator, min_length_m: float) -> np.ndarray:
        """Intersections (K, 2) of a no-U-turn random walk at least ``min_length_m`` long."""
        n = len(self.road_lines)
        node = (int(rng.integers(0, n)), int(rng.integers(0, n)))
        prev = None
        path = [node]
        length = 0.0
        while length < min_length_m:
            options = [nb for nb in self.neighbours(node) if nb != prev] or self.neighbours(node)
            nxt = options[int(rng.integers(0, len(options)))]
            length += float(np.linalg.norm(self.node_xy(nxt) - self.node_xy(node)))
            prev, node = node, nxt
            path.append(node)
        return np.array([self.node_xy(p) for p in path])

    def on_road(self, x: float, y: float, clearance: float) -> bool:
        """Whether (x, y) is within ``clearance`` m of any road's asphalt."""
        lim = self.road_width / 2 + clearance
        return bool(np.min(np.abs(self.road_lines - x)) < lim or np.min(np.abs(self.road_lines - y)) < lim)


CAR_COLORS = ((0.8, 0.1, 0.1), (0.15, 0.25, 0.7), (0.85, 0.85, 0.85), (0.1, 0.1, 0.1), (0.6, 0.6, 0.62),
               (0.75, 0.55, 0.1), (0.1, 0.45, 0.2))


def build_town(env: EnvironmentConfig, rng: np.random.Generator, props_rng: np.random.Generator | None = None,
               n_styles: int = 1, lookalike: tuple[tuple[float, float, float], int] | None = None,
               furniture: bool = True) -> Town:
    """Place roads, buildings, trees, parked cars and street furniture.

    Parameters
    ----------
    env : EnvironmentConfig
    rng : numpy.random.Generator
        Drives the roads' surroundings: buildings, trees, parked cars.
    props_rng : numpy.random.Generator, optional
        Drives the street furniture and the parked cars' body styles (no
        furniture placed when omitted).
    n_styles : int
        Number of car body styles to draw from.
    lookalike : ((r, g, b), style), optional
        Paint and style of the target car; the first ``env.lookalike_cars // 2``
        parked cars copy it (the look-alike distractors).
    furniture : bool
        Place street furniture (with ``props_rng``).
    """
    span = env.blocks * env.block_size_m
    lines = -span / 2 + env.block_size_m * np.arange(env.blocks + 1)
    town = Town(road_lines=lines, road_width=env.road_width_m, half_extent=env.ground_half_extent_m)
    setback = env.road_width_m / 2 + 3.0  # sidewalk and verge
    for bi in range(env.blocks):
        for bj in range(env.blocks):
            x0, x1 = lines[bi] + setback, lines[bi + 1] - setback
            y0, y1 = lines[bj] + setback, lines[bj + 1] - setback
            placed: list[tuple[float, float, float, float]] = []
            for _ in range(env.buildings_per_block):
                for _attempt in range(20):
                    sx = float(rng.uniform(8, min(18, x1 - x0)))
                    sy = float(rng.uniform(8, min(18, y1 - y0)))
                    cx = float(rng.uniform(x0 + sx / 2, x1 - sx / 2))
                    cy = float(rng.uniform(y0 + sy / 2, y1 - sy / 2))
                    if all(abs(cx - px) > (sx + psx) / 2 + 2 or abs(cy - py) > (sy + psy) / 2 + 2
                           for px, py, psx, psy in placed):
                        placed.append((cx, cy, sx, sy))
                        floors = int(rng.integers(2, 7))
                        town.buildings.append(Building((cx, cy), (sx, sy, 3.0 * floors), int(rng.integers(0, 3))))
                        break
    for _ in range(env.trees):
        for _attempt in range(50):
            x, y = rng.uniform(-span / 2 - 10, span / 2 + 10, size=2)
            if town.on_road(x, y, 1.5) or any(abs(x - b.center[0]) < b.size[0] / 2 + 2.5 and
                                               abs(y - b.center[1]) < b.size[1] / 2 + 2.5 for b in town.buildings):
                continue
            town.trees.append(Tree((float(x), float(y)), float(rng.uniform(2.0, 3.5)), float(rng.uniform(1.8, 3.2))))
            break
    n_parked = env.distractor_cars // 2
    for _ in range(n_parked):
        along = bool(rng.integers(0, 2))
        line = float(lines[int(rng.integers(0, len(lines)))])
        seg = int(rng.integers(0, len(lines) - 1))
        margin = env.road_width_m + 2.0  # clear of the intersections
        pos = float(rng.uniform(lines[seg] + margin, lines[seg + 1] - margin))
        side = env.road_width_m / 2 - 1.1 if rng.random() < 0.5 else -(env.road_width_m / 2 - 1.1)
        center = (pos, line + side) if along else (line + side, pos)
        yaw = 0.0 if along else np.pi / 2
        color = CAR_COLORS[int(rng.integers(0, len(CAR_COLORS)))]
        style = int(props_rng.integers(0, n_styles)) if props_rng is not None else 0
        k = len(town.parked_cars)
        if lookalike is not None and k < env.lookalike_cars // 2:
            color, style = lookalike
        town.parked_cars.append(ParkedCar((float(center[0]), float(center[1])), yaw + (np.pi if rng.random() < 0.5 else 0.0),
                                          tuple(color), style))
    if props_rng is not None and furniture:
        _place_props(town, props_rng)
    return town


def _place_props(town: Town, rng: np.random.Generator) -> None:
    """Lamp posts along the kerbs, signs at the corners, benches, bins and bus stops at the sidewalks' outer edge."""
    lines, w2 = town.road_lines, town.road_width / 2
    for c in lines:
        for side in (-1.0, 1.0):
            for k in range(len(lines) - 1):
                a, b = lines[k] + w2 + 2.5, lines[k + 1] - w2 - 2.5  # clear of the crossings
                for along_x in (True, False):
                    def put(kind, s, offset):
                        off = c + side * offset
                        xy = (s, off) if along_x else (off, s)
                        yaw = (-np.pi / 2 if side > 0 else np.pi / 2) if along_x else (np.pi if side > 0 else 0.0)
                        town.props.append(Prop(kind, (float(xy[0]), float(xy[1])), float(yaw)))

                    for s in np.arange(a + float(rng.uniform(0, 6)), b, 18.0):
                        put("lamp", float(s), w2 + 0.35)
                    put("sign", a + 0.5, w2 + 0.45)
                    for s in rng.uniform(a + 3, b - 3, size=int(rng.integers(0, 3))):
                        put(str(rng.choice(["bench", "bin", "bin"])), float(s), w2 + SIDEWALK_M - 0.3)
                    if rng.random() < 0.15:
                        put("bus_stop", float(rng.uniform(a + 6, b - 6)), w2 + SIDEWALK_M + 0.5)


def shadow_offset(env: EnvironmentConfig) -> np.ndarray:
    """Ground displacement of a shadow per metre of height, (2,) m/m (away from the sun)."""
    el, az = np.radians(env.sun_elevation_deg), np.radians(env.sun_azimuth_deg)
    return -np.array([np.cos(az), np.sin(az)]) / np.tan(el)
