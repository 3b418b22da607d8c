"""A seeded outdoor site for the scale-out (issue 15 part 3): buildings, walls and trees on ground.

    site = generate_site(seed, size=200.0, height=30.0)    Site (exact geometry, NED m)
    points = site.sample(n_points, seed)                   (N, 3) float32 surface points
    site.distance(p)                                       exact distance to the solids (K,)

Geometry (NED: z down, the ground is the plane z = 0, the air is z < 0)
    boxes     (B, 2, 3) [min, max] corners: buildings on a street grid (blocks of ``block`` m
              with streets of ``street`` m between them, 1-4 buildings a block, 4-25 m tall) and
              walls (0.3 m thick, 1.5-3 m tall) along some streets' edges
    trees     (T, 4) crown spheres [centre, radius] on trunks (0.4 m square boxes in ``boxes``)
              along the streets
    bounds    [0, 0, -height] .. [size, size, 0.5]: half a metre below the ground, so that the
              ground points lie inside every grid over the site and mid-cell in 1 m cells (a
              noisy ground return stays in its cell)
A border of ``border`` m and the streets stay free of buildings, so a route across the site
always exists at low altitude.

``sample`` is what a LiDAR survey would give: points on every exposed surface (box faces but
the bottom, sphere crowns, the ground), stratified: each face is cut into cells of spacing
s = sqrt(area / n_points) with one uniform point per cell, so every surface point has a sample
within s sqrt(2) (``max_gap``): the bound the tests use between the sampled map and the truth.
Everything is drawn with ``numpy.random.default_rng(seed)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from guidance.errors import InvalidInputError
from guidance.obstacle_map import sample_box_surface

TRUNK = 0.4  # m, square trunk side
WALL_THICK = 0.3  # m


@dataclass(frozen=True)
class Site:
    """The exact geometry of one site (see the module docstring)."""

    size: float
    height: float
    boxes: np.ndarray  # (B, 2, 3) NED m [min, max]
    trees: np.ndarray  # (T, 4) crown centre NED m, radius m
    kinds: tuple[str, ...]  # per box: "building", "wall" or "trunk"

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return np.array([0.0, 0.0, -self.height]), np.array([self.size, self.size, 0.5])

    def surface_area(self) -> float:
        """m^2 of every sampled surface: the ground, box faces but the bottom, crowns."""
        ext = self.boxes[:, 1] - self.boxes[:, 0]
        faces = ext[:, 0] * ext[:, 1] + 2 * ext[:, 2] * (ext[:, 0] + ext[:, 1])
        return float(self.size**2 + faces.sum() + (4 * np.pi * self.trees[:, 3] ** 2).sum())

    def spacing(self, n_points: int) -> float:
        """The sample spacing s that gives about ``n_points`` points."""
        if not isinstance(n_points, (int, np.integer)) or n_points < 1:
            raise InvalidInputError(f"n_points: expected an integer >= 1, got {n_points!r}")
        return float(np.sqrt(self.surface_area() / n_points))

    def max_gap(self, n_points: int) -> float:
        """Farthest a surface point can be from its nearest sample (m)."""
        return self.spacing(n_points) * np.sqrt(2.0)

    def distance(self, p, chunk: int = 4096) -> np.ndarray:
        """Exact Euclidean distance from points p (K, 3) to the union of boxes, crowns and the
        ground half-space z >= 0 (0 inside any of them)."""
        p = np.atleast_2d(np.asarray(p, float))
        out = np.empty(len(p))
        lo, hi = self.boxes[:, 0], self.boxes[:, 1]
        c, r = self.trees[:, :3], self.trees[:, 3]
        for s in range(0, len(p), chunk):
            q = p[s : s + chunk, None, :]
            d_box = np.linalg.norm(np.maximum(np.maximum(lo - q, q - hi), 0.0), axis=2)
            best = np.maximum(-p[s : s + chunk, 2], 0.0)
            if len(lo):
                best = np.minimum(best, d_box.min(1))
            if len(c):
                d_sph = np.maximum(np.linalg.norm(q - c, axis=2) - r, 0.0)
                best = np.minimum(best, d_sph.min(1))
            out[s : s + chunk] = best
        return out

    def sample(self, n_points: int, seed: int = 0) -> np.ndarray:
        """About ``n_points`` stratified surface points (N, 3) float32, NED m."""
        s = self.spacing(n_points)
        rng = np.random.default_rng(seed)
        parts = [_rect(rng, 0.0, self.size, 0.0, self.size, 0.0, s)]  # the ground
        for lo, hi in self.boxes:
            parts.append(_rect(rng, lo[0], hi[0], lo[1], hi[1], lo[2], s))  # the top face
            for axis in (0, 1):
                for side in (lo[axis], hi[axis]):
                    parts.append(_side(rng, lo, hi, axis, side, s))
        for cx, cy, cz, r in self.trees:
            parts.append(_sphere(rng, np.array([cx, cy, cz]), r, s))
        return np.concatenate(parts).astype(np.float32)


def _grid(rng, a0, a1, b0, b1, s) -> tuple[np.ndarray, np.ndarray]:
    """One uniform point per cell of a (a, b) rectangle cut into cells of about s."""
    na, nb = max(int(np.ceil((a1 - a0) / s)), 1), max(int(np.ceil((b1 - b0) / s)), 1)
    ia, ib = np.meshgrid(np.arange(na), np.arange(nb), indexing="ij")
    ua = a0 + (ia.ravel() + rng.random(ia.size)) * (a1 - a0) / na
    ub = b0 + (ib.ravel() + rng.random(ib.size)) * (b1 - b0) / nb
    return ua, ub


def _rect(rng, x0, x1, y0, y1, z, s) -> np.ndarray:
    """A horizontal rectangle at down-coordinate z: the ground, or a box's top face."""
    ux, uy = _grid(rng, x0, x1, y0, y1, s)
    return np.stack([ux, uy, np.full(ux.size, z)], axis=1)


def _side(rng, lo, hi, axis: int, value: float, s: float) -> np.ndarray:
    """A vertical face of a box at coordinate ``value`` along ``axis`` (0: north, 1: east)."""
    other = 1 - axis
    ua, uz = _grid(rng, lo[other], hi[other], lo[2], hi[2], s)
    out = np.empty((ua.size, 3))
    out[:, axis], out[:, other], out[:, 2] = value, ua, uz
    return out


def _sphere(rng, c, r, s) -> np.ndarray:
    """A Fibonacci lattice of area / s^2 points on a sphere, randomly turned about z."""
    n = max(int(np.ceil(4 * np.pi * r * r / (s * s))), 8)
    k = np.arange(n) + 0.5
    z = 1.0 - 2.0 * k / n
    phi = np.pi * (1.0 + 5**0.5) * k + rng.uniform(0, 2 * np.pi)
    rho = np.sqrt(1.0 - z * z)
    return c + r * np.stack([rho * np.cos(phi), rho * np.sin(phi), z], axis=1)


def generate_site(
    seed: int,
    size: float = 200.0,
    height: float = 30.0,
    *,
    block: float = 30.0,
    street: float = 10.0,
    border: float = 8.0,
    wall_prob: float = 0.5,
    trees_per_street: float = 0.08,
) -> Site:
    """The site of one seed (see the module docstring). ``trees_per_street`` is trees per
    metre of street edge."""
    if not (np.isfinite(size) and size >= 20.0):
        raise InvalidInputError(f"size: expected >= 20 m, got {size!r}")
    if not (np.isfinite(height) and height >= 10.0):
        raise InvalidInputError(f"height: expected >= 10 m, got {height!r}")
    if not (block > street > 2.0 and border >= 0):
        raise InvalidInputError(f"block {block}, street {street}, border {border}: expected "
                                "block > street > 2 m and border >= 0")
    rng = np.random.default_rng(seed)
    boxes, kinds, trees = [], [], []
    inner = size - 2 * border
    n_blocks = max(int(np.floor((inner + street) / block)), 1)
    pitch = (inner + street) / n_blocks  # block + street, stretched to fill the site
    lot = pitch - street
    top = min(25.0, height - 5.0)
    for bi in range(n_blocks):
        for bj in range(n_blocks):
            x0, y0 = border + bi * pitch, border + bj * pitch
            n_split = int(rng.integers(1, 3))  # 1 or 2 buildings per side of the block
            w = lot / n_split
            for a in range(n_split):
                for b in range(n_split):
                    if rng.random() < 0.15:
                        continue  # an empty lot
                    ext = rng.uniform(0.5, 0.9, 2) * w
                    off = rng.uniform(0.0, 1.0, 2) * (w - ext)
                    lo = np.array([x0 + a * w + off[0], y0 + b * w + off[1], -rng.uniform(4, top)])
                    hi = np.array([lo[0] + ext[0], lo[1] + ext[1], 0.0])
                    boxes.append((lo, hi))
                    kinds.append("building")
            # a wall along the block's north or west edge, inside the lot
            if rng.random() < wall_prob:
                length, h = rng.uniform(0.4, 0.9) * lot, rng.uniform(1.5, 3.0)
                start = rng.uniform(0, lot - length)
                if rng.random() < 0.5:
                    lo = np.array([x0 - 1.0 - WALL_THICK, y0 + start, -h])
                    hi = np.array([x0 - 1.0, y0 + start + length, 0.0])
                else:
                    lo = np.array([x0 + start, y0 - 1.0 - WALL_THICK, -h])
                    hi = np.array([x0 + start + length, y0 - 1.0, 0.0])
                boxes.append((lo, hi))
                kinds.append("wall")
    # trees: along the streets' centre lines, off the crossings
    n_trees = int(rng.poisson(trees_per_street * 2 * n_blocks * size))
    for _ in range(n_trees):
        along = rng.uniform(border, size - border)
        k = int(rng.integers(0, max(n_blocks - 1, 1)))
        across = border + (k + 1) * pitch - street / 2 + rng.uniform(-2.0, 2.0)
        if n_blocks == 1:
            across = rng.uniform(2.0, border) if border > 4 else size / 2
        xy = np.array([along, across]) if rng.random() < 0.5 else np.array([across, along])
        r, trunk_h = rng.uniform(1.2, 2.5), rng.uniform(1.5, 3.0)
        trees.append([xy[0], xy[1], -(trunk_h + r), r])
        boxes.append((np.array([xy[0] - TRUNK / 2, xy[1] - TRUNK / 2, -trunk_h]),
                      np.array([xy[0] + TRUNK / 2, xy[1] + TRUNK / 2, 0.0])))
        kinds.append("trunk")
    return Site(
        size=float(size),
        height=float(height),
        boxes=np.array(boxes, float).reshape(-1, 2, 3),
        trees=np.array(trees, float).reshape(-1, 4),
        kinds=tuple(kinds),
    )


# ---------------------------------------------------------------- the site as a world file
def crowns_as_boxes(site: Site) -> Site:
    """The site with each crown sphere replaced by its bounding cube (kind "crown"): a world
    file holds boxes only, and the cube holds the sphere, so clearing it clears the tree."""
    if not len(site.trees):
        return site
    c, r = site.trees[:, :3], site.trees[:, 3:4]
    cubes = np.stack([c - r, c + r], axis=1)
    return Site(size=site.size, height=site.height,
                boxes=np.concatenate([site.boxes, cubes]), trees=np.zeros((0, 4)),
                kinds=site.kinds + ("crown",) * len(cubes))


def site_world(site: Site, name: str, start, goals: dict) -> dict:
    """A world file (common/world.py's JSON) of the site: every box an obstacle (crowns as
    cubes, ``crowns_as_boxes``), the floor z = 0 the bounds' max, ``start`` and named
    ``goals`` (NED m). The SITL's collision check and the daemon's site map read the same."""
    boxed = crowns_as_boxes(site)
    counts = {k: boxed.kinds.count(k) for k in dict.fromkeys(boxed.kinds)}
    return {
        "name": name,
        "description": f"generated site {site.size:g} x {site.size:g} x {site.height:g} m: "
                       + ", ".join(f"{n} {k}s" for k, n in counts.items()),
        "bounds": {"min": [0.0, 0.0, -site.height], "max": [site.size, site.size, 0.0]},
        "obstacles": [{"name": f"{k}{i}", "min": [round(float(v), 4) for v in lo],
                       "max": [round(float(v), 4) for v in hi]}
                      for i, ((lo, hi), k) in enumerate(zip(boxed.boxes, boxed.kinds,
                                                            strict=True))],
        "start": [float(v) for v in start],
        "goals": {k: [float(v) for v in g] for k, g in goals.items()},
    }


def world_site(world) -> Site:
    """The ``Site`` of a site world (``site_world``): its boxes, no spheres, the floor at the
    bounds' max z = 0 (a world whose floor is elsewhere is not a site)."""
    lo, hi = world.bounds.min, world.bounds.max
    if abs(float(hi[2])) > 1e-9 or np.any(lo[:2] != 0.0) or hi[0] != hi[1]:
        raise InvalidInputError(f"world {world.name!r}: a site world has bounds [0, 0, -h] .. "
                                f"[s, s, 0], got {lo.tolist()} .. {hi.tolist()}")
    boxes = np.array([[b.min, b.max] for b in world.obstacles], float).reshape(-1, 2, 3)
    return Site(size=float(hi[0]), height=float(-lo[2]), boxes=boxes, trees=np.zeros((0, 4)),
                kinds=tuple(b.name.rstrip("0123456789") for b in world.obstacles))


def site_points(site: Site, spacing: float) -> np.ndarray:
    """Regular surface samples (N, 3) float32 at most ``spacing`` apart on every box (all six
    faces, as ObstacleMap.from_world) and on the ground: no surface point is farther than
    spacing / sqrt(2) from a sample, the bound a flight's true clearance can lose."""
    if len(site.trees):
        raise InvalidInputError("site_points: the crowns are spheres; crowns_as_boxes(site) first")
    if not (np.isfinite(spacing) and spacing > 0):
        raise InvalidInputError(f"spacing: expected > 0 m, got {spacing!r}")
    n = int(np.ceil(site.size / spacing)) + 1
    g = np.linspace(0.0, site.size, n)
    gx, gy = np.meshgrid(g, g, indexing="ij")
    parts = [np.stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)], axis=1)]
    parts += [sample_box_surface(lo, hi, spacing) for lo, hi in site.boxes]
    return np.concatenate(parts).astype(np.float32)
