"""Our separating-axis box test against highway-env's polygon test."""

import numpy as np
from highway_env import utils
from highway_env.road.road import Road

from optima.config import ScenarioConfig
from optima.sim import kernels
from optima.sim.reference import vehicle_class


def test_box_overlap_agrees_with_highway_polygons_on_10000_pairs(geo, rng):
    cfg = ScenarioConfig()
    cls = vehicle_class(cfg)
    road = Road(network=geo.network)
    n = 10_000
    a = np.column_stack([rng.uniform(-3, 3, (n, 2)), rng.uniform(-np.pi, np.pi, n)])
    b = np.column_stack([rng.uniform(-3, 3, (n, 2)) + rng.uniform(-4, 4, (n, 2)), rng.uniform(-np.pi, np.pi, n)])
    overlaps = 0
    zero = np.zeros(2)
    for (ax, ay, ah), (bx, by, bh) in zip(a, b):
        va, vb = cls(road, [ax, ay], ah, 0.0), cls(road, [bx, by], bh, 0.0)
        ref = utils.are_polygons_intersecting(va.polygon(), vb.polygon(), zero, zero)[0]
        ours = kernels.boxes_overlap(ax, ay, ah, bx, by, bh, cfg.vehicle_length / 2, cfg.vehicle_width / 2)
        assert ours == ref, (ax, ay, ah, bx, by, bh)
        overlaps += ours
    assert 0.2 * n < overlaps < 0.8 * n  # both outcomes well represented


def test_pairwise_kernel_matches_is_colliding(geo, rng):
    cfg = ScenarioConfig()
    cls = vehicle_class(cfg)
    road = Road(network=geo.network)
    e, n = 4, 30
    x, y = rng.uniform(-15, 15, (e, n)), rng.uniform(-15, 15, (e, n))
    h = rng.uniform(-np.pi, np.pi, (e, n))
    solid = rng.random((e, n)) < 0.9
    contact, dist = np.zeros((e, n, n), dtype=bool), np.zeros((e, n, n))
    kernels.pairwise(x, y, h, solid, cfg.vehicle_length, cfg.vehicle_width, contact, dist)
    for k in range(e):
        vs = [cls(road, [x[k, i], y[k, i]], h[k, i], 0.0) for i in range(n)]
        for i in range(n):
            for j in range(n):
                expected = i != j and solid[k, i] and solid[k, j] and vs[i]._is_colliding(vs[j], 0.0)[0]
                assert contact[k, i, j] == expected
    assert contact.any()
