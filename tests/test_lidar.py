"""Lidar: exact against a slow pure-Python ray caster, consistent with highway-env's binned lidar."""

import math
from types import SimpleNamespace

import numpy as np
from highway_env.envs.common.observation import LidarObservation
from highway_env.road.road import Road

from optima.config import ScenarioConfig
from optima.sim import kernels
from optima.sim.reference import vehicle_class


def slow_lidar(ox, oy, oh, boxes, length, width, beams, max_range):
    """Ray against each box edge (segment intersection), one beam and one box at a time."""
    out = []
    for k in range(beams):
        a = oh + 2 * math.pi * k / beams
        ux, uy = math.cos(a), math.sin(a)
        best = max_range
        for bx, by, bh in boxes:
            c, s = math.cos(bh), math.sin(bh)
            rx, ry = c * (ox - bx) + s * (oy - by), -s * (ox - bx) + c * (oy - by)
            if abs(rx) <= length / 2 and abs(ry) <= width / 2:
                best = 0.0
                continue
            corners = [(bx + c * px - s * py, by + s * px + c * py)
                       for px, py in ((length / 2, width / 2), (-length / 2, width / 2),
                                      (-length / 2, -width / 2), (length / 2, -width / 2))]
            for (x1, y1), (x2, y2) in zip(corners, corners[1:] + corners[:1]):
                ex, ey = x2 - x1, y2 - y1
                den = ux * ey - uy * ex
                if abs(den) < 1e-15:
                    continue
                t = ((x1 - ox) * ey - (y1 - oy) * ex) / den
                u = ((x1 - ox) * uy - (y1 - oy) * ux) / den
                if t >= 0 and 0 <= u <= 1:
                    best = min(best, t)
        out.append(best)
    return np.array(out)


def test_lidar_matches_slow_exact_reference(rng):
    cfg = ScenarioConfig()
    e, n = 3, 25
    x, y = rng.uniform(-30, 30, (e, n)), rng.uniform(-30, 30, (e, n))
    h = rng.uniform(-np.pi, np.pi, (e, n))
    solid = rng.random((e, n)) < 0.85
    observe = np.ones((e, n), dtype=bool)
    out = np.zeros((e, n, cfg.lidar_beams))
    kernels.lidar(x, y, h, solid, observe, cfg.vehicle_length, cfg.vehicle_width, cfg.lidar_beams,
                  cfg.lidar_range, out)
    hits = 0
    for k in range(e):
        for i in range(n):
            boxes = [(x[k, j], y[k, j], h[k, j]) for j in range(n) if j != i and solid[k, j]]
            ref = slow_lidar(x[k, i], y[k, i], h[k, i], boxes, cfg.vehicle_length, cfg.vehicle_width,
                             cfg.lidar_beams, cfg.lidar_range)
            np.testing.assert_allclose(out[k, i], ref, atol=1e-4)
            hits += (ref < cfg.lidar_range).sum()
    assert hits > 500


def test_lidar_consistent_with_highway_lidar_up_to_binning(geo, rng):
    """Facing east (beam k = highway cell k): equal on every beam except two highway-env approximations.

    - the centre cell of each box takes `centre distance - width / 2`, which is never farther than the ray;
    - its sector logic sometimes skips a beam that does hit a box (it then reports something farther); such
      beams must be confirmed by the slow exact reference and stay rare.
    """
    cfg = ScenarioConfig()
    cls = vehicle_class(cfg)
    road = Road(network=geo.network)
    lidar = LidarObservation(SimpleNamespace(road=road, vehicle=None), cells=cfg.lidar_beams,
                             maximum_range=cfg.lidar_range, normalize=False)
    step = 2 * np.pi / cfg.lidar_beams
    compared = missed = 0
    for _ in range(60):
        n = 12
        x, y = rng.uniform(-35, 35, (1, n)), rng.uniform(-35, 35, (1, n))
        x[0, 0] = y[0, 0] = 0.0
        far = np.hypot(x, y) >= 4.0  # the observer's centre stays outside every box
        x[0, 1:][~far[0, 1:]] += 8.0
        h = rng.uniform(-np.pi, np.pi, (1, n))
        h[0, 0] = 0.0
        road.vehicles = [cls(road, [x[0, j], y[0, j]], h[0, j], 0.0) for j in range(n)]
        lidar.observer_vehicle = road.vehicles[0]
        ref = lidar.trace(np.zeros(2), np.zeros(2))[:, 0]
        solid = np.ones((1, n), dtype=bool)
        observe = np.zeros((1, n), dtype=bool)
        observe[0, 0] = True
        ours = np.zeros((1, n, cfg.lidar_beams))
        kernels.lidar(x, y, h, solid, observe, cfg.vehicle_length, cfg.vehicle_width, cfg.lidar_beams,
                      cfg.lidar_range, ours)
        centre_cells = {int(np.floor((np.arctan2(y[0, j], x[0, j]) + step / 2) / step)) % cfg.lidar_beams
                        for j in range(1, n) if np.hypot(x[0, j], y[0, j]) <= cfg.lidar_range}
        exact = None
        for k in range(cfg.lidar_beams):
            diff = ref[k] - ours[0, 0, k]
            if diff < -1e-4:
                assert k in centre_cells, (k, ref[k], ours[0, 0, k])  # only the shortcut sees nearer
            elif diff > 1e-4:
                if exact is None:
                    boxes = [(x[0, j], y[0, j], h[0, j]) for j in range(1, n)]
                    exact = slow_lidar(0.0, 0.0, 0.0, boxes, cfg.vehicle_length, cfg.vehicle_width,
                                       cfg.lidar_beams, cfg.lidar_range)
                assert abs(exact[k] - ours[0, 0, k]) <= 1e-4
                missed += 1
            compared += k not in centre_cells
    assert compared > 2000
    assert missed <= 0.01 * compared


def test_atan2_approx_within_its_stated_bound():
    """The lidar widens each sector by more than ATAN2_ERROR; the bound must hold in every octant."""
    angles = np.linspace(-np.pi, np.pi, 200_001)
    for radius in (1e-3, 1.0, 57.0):
        ys, xs = radius * np.sin(angles), radius * np.cos(angles)
        approx = np.array([kernels.atan2_approx(a, b) for a, b in zip(ys[::7], xs[::7])])
        error = np.abs(np.angle(np.exp(1j * (approx - np.arctan2(ys[::7], xs[::7])))))
        assert error.max() <= kernels.ATAN2_ERROR
    assert kernels.atan2_approx(0.0, 0.0) == 0.0


def test_lidar_exact_in_packed_traffic(rng):
    """Vehicles a little more than a length apart, every beam near a sector edge somewhere: still exact."""
    cfg = ScenarioConfig()
    gx, gy = np.meshgrid(np.arange(6) * 5.6, np.arange(6) * 2.4)
    x = (gx.ravel() + rng.uniform(-0.2, 0.2, 36))[None]
    y = (gy.ravel() + rng.uniform(-0.1, 0.1, 36))[None]
    h = rng.uniform(-0.05, 0.05, (1, 36))
    solid, observe = np.ones((1, 36), dtype=bool), np.ones((1, 36), dtype=bool)
    out = np.zeros((1, 36, cfg.lidar_beams))
    kernels.lidar(x, y, h, solid, observe, cfg.vehicle_length, cfg.vehicle_width, cfg.lidar_beams,
                  cfg.lidar_range, out)
    for i in rng.choice(36, 8, replace=False):
        boxes = [(x[0, j], y[0, j], h[0, j]) for j in range(36) if j != i]
        ref = slow_lidar(x[0, i], y[0, i], h[0, i], boxes, cfg.vehicle_length, cfg.vehicle_width,
                         cfg.lidar_beams, cfg.lidar_range)
        np.testing.assert_allclose(out[0, i], ref, atol=1e-4)
