"""``tacguide corridor``: the convex region around a position in a world, printed and drawn.

    tacguide corridor --world lwall_cage --position 6.8,3.8,-1 [--method sdp|greedy] [--png out.png]

The local box is cut to the world's bounds (the flight volume; a floor that is not an
obstacle still bounds the region). Prints the region (planes, volume, per-phase timing, or
the failure) and, with ``--png``,
draws a top view (north-east at the position's depth) and a side view (north-down at the
position's east): the obstacle points near the vehicle, the ellipsoid's outline, and the
slice of the region through the position, with the vehicle's radius.
Exit status: 0 a region was made, 1 the generator returned a failure, 2 bad arguments.
"""

from __future__ import annotations

import sys

import numpy as np


def register(sub) -> None:
    p = sub.add_parser(
        "corridor",
        help="compute and draw the convex region around a position",
        description=__doc__.splitlines()[0].split(": ", 1)[1],
    )
    p.add_argument(
        "--world", required=True, help="world file, or a shipped world name (lwall_cage, box_room)"
    )
    p.add_argument(
        "--position", required=True, help="x,y,z in NED metres (z negative above the floor)"
    )
    p.add_argument(
        "--method",
        choices=["sdp", "greedy"],
        default=None,
        help="sdp (thesis chapter 5) or greedy (plane-only); default: the library's default",
    )
    p.add_argument("--radius", type=float, default=0.25, help="vehicle radius, m (default 0.25)")
    p.add_argument(
        "--box-half", type=float, default=2.0, help="half side of the local box, m (default 2)"
    )
    p.add_argument(
        "--spacing", type=float, default=0.05, help="surface sample spacing of the boxes, m"
    )
    p.add_argument("--png", default=None, help="write the picture to this file")
    p.set_defaults(func=run)


def _parse_position(text: str) -> np.ndarray:
    try:
        p = np.array([float(v) for v in text.split(",")])
    except ValueError:
        raise ValueError(f"--position: expected x,y,z (three numbers), got {text!r}") from None
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise ValueError(f"--position: expected three finite numbers x,y,z, got {text!r}")
    return p


def run(args) -> int:
    from service.compile_notice import compile_notice
    from service.lean_cache_load import lean_cache_loads

    with compile_notice("corridor"), lean_cache_loads():
        return _corridor(args)


def _corridor(args) -> int:
    from common.world import WorldError, load_world
    from guidance.corridor import DEFAULT_METHOD, generate_region
    from guidance.corridor.polytope import volume
    from guidance.errors import GuidanceError
    from guidance.obstacle_map import ObstacleMap

    try:
        position = _parse_position(args.position)
        world = load_world(args.world)
        omap = ObstacleMap.from_world(
            world, resolution=0.1, vehicle_radius=args.radius, surface_spacing=args.spacing
        )
        region = generate_region(
            omap,
            position,
            method=args.method or DEFAULT_METHOD,
            box_half=args.box_half,
            bounds=(world.bounds.min, world.bounds.max),
        )
    except (ValueError, WorldError, GuidanceError) as exc:
        print(f"tacguide corridor: {exc}", file=sys.stderr)
        return 2
    timing = ", ".join(f"{k} {1e3 * v:.2f} ms" for k, v in region.timing.items())
    print(
        f"world {world.name}: {len(omap.points)} obstacle points; position {position.tolist()} m; "
        f"method {region.method.value}; radius {region.vehicle_radius} m; box +-{region.box_half} m"
    )
    if region.ok:
        print(
            f"region: {region.n_planes} planes (6 of the local box), {len(region.b_soft)} soft; "
            f"volume {volume(region.A, region.b, position):.2f} m^3; "
            f"{region.n_points} points in the crop; "
            f"{region.n_cuts} SDP cut rounds; {region.n_repair} repair planes"
        )
        if region.ellipsoid is not None:
            print(
                f"ellipsoid: centre {np.round(region.ellipsoid.centre, 3).tolist()} m, "
                f"semi-axes {np.round(region.ellipsoid.semi_axes, 3).tolist()} m"
            )
        for a, b in zip(region.A, region.b, strict=True):
            print(f"  {a[0]:+.3f} x {a[1]:+.3f} y {a[2]:+.3f} z <= {b:+.3f}")
    else:
        print(f"no region: {region.reason}")
    print(f"timing: {timing}")
    if args.png:
        draw(args.png, omap.points, region, world.name)
        print(f"wrote {args.png}")
    return 0 if region.ok else 1


def draw(path: str, points: np.ndarray, region, title: str) -> None:
    from scipy.spatial import ConvexHull

    from guidance.corridor.ellipsoid import sample_boundary
    from guidance.corridor.polytope import slice_polygon
    from service.draw import pyplot

    plt = pyplot()

    p, h = region.position, region.box_half + 0.5
    near = points[np.all(np.abs(points - p) <= h, axis=1)]
    fig, axes = plt.subplots(1, 2, figsize=(12, 5.5))
    views = [
        ((1, 0), 2, "top view at the vehicle's depth", "east y (m)", "north x (m)"),
        ((0, 2), 1, "side view at the vehicle's east", "north x (m)", "down z (m)"),
    ]
    for ax, ((i, j), k, name, xl, yl) in zip(axes, views, strict=True):
        slab = near[np.abs(near[:, k] - p[k]) <= 0.3]
        ax.scatter(near[:, i], near[:, j], s=1, c="0.8", label="obstacle points (all depths)")
        ax.scatter(
            slab[:, i], slab[:, j], s=2, c="k", label="obstacle points within 0.3 m of the slice"
        )
        if region.ok:
            poly = slice_polygon(region.A, region.b, p, (i, j))
            if len(poly):
                closed = np.vstack([poly, poly[:1]])
                ax.fill(closed[:, 0], closed[:, 1], alpha=0.25, color="tab:blue")
                ax.plot(closed[:, 0], closed[:, 1], color="tab:blue", label="region slice (centre)")
            soft = slice_polygon(
                np.vstack([region.A[:6], region.A_soft]),
                np.concatenate([region.b[:6], region.b_soft]),
                p,
                (i, j),
            )
            if len(soft):
                closed = np.vstack([soft, soft[:1]])
                ax.plot(
                    closed[:, 0], closed[:, 1], "--", color="tab:blue", lw=0.8, label="soft rows"
                )
        if region.ellipsoid is not None:
            half = sample_boundary(region.ellipsoid, 30, 61)  # theta in [-pi/2, 0]: mirror it
            e2 = np.vstack([half, 2.0 * region.ellipsoid.centre - half])[:, [i, j]]
            hull = e2[ConvexHull(e2).vertices]
            hull = np.vstack([hull, hull[:1]])
            ax.plot(hull[:, 0], hull[:, 1], color="tab:orange", label="ellipsoid (outline)")
        ax.add_patch(
            plt.Circle(
                (p[i], p[j]), region.vehicle_radius, color="tab:red", alpha=0.6, label="vehicle"
            )
        )
        ax.set(
            title=f"{title}: {name}",
            xlabel=xl,
            ylabel=yl,
            aspect="equal",
            xlim=(p[i] - h, p[i] + h),
            ylim=(p[j] - h, p[j] + h),
        )
        if j == 2:
            ax.invert_yaxis()
    status = (
        f"{region.method.value}: {region.n_planes} planes"
        if region.ok
        else f"no region: {region.reason}"
    )
    fig.suptitle(status, fontsize=10)
    axes[0].legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
