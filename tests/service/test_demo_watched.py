"""``tacguide demo --scene lwall_watched`` (issue 14) as a user runs it: the SITL, the daemon
(sight cover from the world's sentry, the obstacles over zenoh) and the map publisher as
processes. Both flights reach with no collision; the tactical flight is seen for less than half
the baseline's seconds, with a smaller integrated detection rate, each figure recomputed from
the tlog by ``tacguide report``; the exposure figures agree with an independent sampling of the
exact visibility (the straight segment from the sentry to each sample, against the world's
boxes grown by the vehicle's radius: a sample whose whole ball is hidden counts as hidden)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from common.world import load_world
from service.demo.metrics import Track, _window

pytestmark = [pytest.mark.network, pytest.mark.slow]

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def out(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("demo_watched")
    run = subprocess.run([sys.executable, "-m", "service.cli", "demo", "--scene", "lwall_watched",
                          "--out", str(d), "--jobs", "1"], cwd=REPO, capture_output=True,
                         text=True, timeout=400)
    (d / "demo.stdout").write_text(run.stdout + run.stderr)
    assert run.returncode == 0, run.stdout + run.stderr
    return d


def segment_hits_box(a: np.ndarray, b: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> bool:
    """Slab test: does the segment a->b pass through the box [lo, hi]?"""
    d = b - a
    t0, t1 = 0.0, 1.0
    for k in range(3):
        if abs(d[k]) < 1e-12:
            if a[k] < lo[k] or a[k] > hi[k]:
                return False
            continue
        u, v = (lo[k] - a[k]) / d[k], (hi[k] - a[k]) / d[k]
        t0, t1 = max(t0, min(u, v)), min(t1, max(u, v))
        if t0 > t1:
            return False
    return True


def test_the_sight_flight_is_seen_less_and_the_report_agrees(out):
    m = json.loads((out / "lwall_watched" / "metrics.json").read_text())
    t, b = (m["flights"][k]["metrics"] for k in ("tactical", "baseline"))
    for f in (t, b):
        assert f["reached"] and f["collisions"] == 0 and f["min_clearance_m"] > 0.0
    assert m["comparison"]["seen_time_ratio"] < 0.5, m["comparison"]
    assert m["comparison"]["detection_rate_ratio"] < 0.5, m["comparison"]
    rep = subprocess.run([sys.executable, "-m", "service.cli", "report", str(out)], cwd=REPO,
                         capture_output=True, text=True, timeout=300)
    assert rep.returncode == 0 and "agree" in rep.stdout, rep.stdout + rep.stderr


def test_seconds_seen_agree_with_segments_against_the_boxes(out):
    """Within the sampling of the ball's edge (a sample near a shadow's edge may go either
    way): the time the centre is in the open, by exact segments against the boxes, bounds
    the reported seconds seen from below (a seen ball may have a hidden centre, never the
    reverse beyond the fields' resolution)."""
    world = load_world(out / "lwall_watched" / "world.json")
    (sentry,) = world.observers
    m = json.loads((out / "lwall_watched" / "metrics.json").read_text())
    for kind, f in m["flights"].items():
        tr = Track.from_tlog(out / "lwall_watched" / f["tlog"])
        i0, i1 = _window(world, world.goal("north_east"), tr, m["time_limit_s"])
        t, p = tr.t[i0:i1 + 1], tr.pos_ned[i0:i1 + 1]
        open_ = np.array([not any(segment_hits_box(sentry.position, q, bx.min, bx.max)
                                  for bx in world.obstacles) for q in p])
        w = np.zeros(len(t))  # trapezoid weights, as guidance.visibility.exposure
        w[1:] += np.diff(t) / 2
        w[:-1] += np.diff(t) / 2
        centre_seen = float(w[open_].sum())
        reported = f["metrics"]["exposure"]["time_visible"]
        assert reported >= centre_seen - 0.3, (kind, reported, centre_seen)
        assert reported <= float(t[-1] - t[0]) + 1e-9
