"""Route coordinates from our kernels against highway-env's lanes."""

import numpy as np

from optima.sim import kernels
from optima.sim.geometry import SEGMENT_FIELDS


def test_segment_coordinates_match_highway_lanes(geo, rng):
    routes = geo.routes
    worst = 0.0
    for r, lanes in enumerate(routes.lanes):
        for k, lane in enumerate(lanes):
            pts = rng.uniform(-90, 90, (400, 2))
            one = np.ascontiguousarray(routes.segments[r, k:k + 1].reshape(1, 1, SEGMENT_FIELDS))
            s, lat, head = np.empty(400), np.empty(400), np.empty(400)
            seg = np.empty(400, dtype=np.int64)
            kernels.route_coordinates(pts[:, 0].copy(), pts[:, 1].copy(), np.zeros(400, dtype=np.int64), one,
                                      s, lat, head, seg)
            s -= routes.segments[r, k, 7]  # the kernel adds the segment's offset along its route
            for p, si, li, hi in zip(pts, s, lat, head):
                ref_s, ref_lat = lane.local_coordinates(p)
                ref_h = lane.heading_at(ref_s)
                worst = max(worst, abs(si - ref_s), abs(li - ref_lat), abs(np.angle(np.exp(1j * (hi - ref_h)))))
    assert worst <= 1e-4
    assert sum(len(lanes) for lanes in routes.lanes) * 400 >= 10_000


def test_route_projection_matches_nearest_highway_lane(geo, rng):
    routes = geo.routes
    m = 3000
    route = rng.integers(0, len(routes.lanes), m)
    pts = rng.uniform(-80, 80, (m, 2))
    s, lat, head = np.empty(m), np.empty(m), np.empty(m)
    seg = np.empty(m, dtype=np.int64)
    kernels.route_coordinates(pts[:, 0].copy(), pts[:, 1].copy(), route, routes.segments, s, lat, head, seg)
    for i in range(m):
        lanes = routes.lanes[route[i]]
        k = int(np.argmin([lane.distance(pts[i]) for lane in lanes]))
        ref_s, ref_lat = lanes[k].local_coordinates(pts[i])
        offset = sum(lane.length for lane in lanes[:k])
        assert seg[i] == k
        assert abs(s[i] - (offset + ref_s)) <= 1e-4 and abs(lat[i] - ref_lat) <= 1e-4


def test_route_points_lie_on_highway_lanes(geo, rng):
    routes = geo.routes
    m = 500
    route = rng.integers(0, len(routes.lanes), m)
    query = rng.uniform(0, routes.length[route][:, None], (m, 3))
    px, py = np.empty((m, 3)), np.empty((m, 3))
    kernels.route_points(route, query, routes.segments, routes.length, px, py)
    for i in range(m):
        for j in range(3):
            s = query[i, j]
            for lane in routes.lanes[route[i]]:
                if s <= lane.length:
                    break
                s -= lane.length
            np.testing.assert_allclose([px[i, j], py[i, j]], lane.position(s, 0.0), atol=1e-6)


def test_routes_are_connected_and_turns_follow_lane_rules(geo):
    routes = geo.routes
    for r, lanes in enumerate(routes.lanes):
        for a, b in zip(lanes, lanes[1:]):
            np.testing.assert_allclose(a.position(a.length, 0), b.position(0, 0), atol=1e-9)
            assert abs(np.angle(np.exp(1j * (a.heading_at(a.length) - b.heading_at(0))))) < 1e-9
        if routes.lane[r] == 0:
            assert routes.turn[r] in (0, 1)  # left lane: left or straight
        else:
            assert routes.turn[r] in (1, 2)  # right lane: right or straight
    assert len(routes.lanes) == 16
