"""Numba kernels for the loops numpy cannot express well: route projection, lidar, box contacts.

Each kernel is plain loops over (environment, vehicle[, other]) on float64 arrays, compiled once and cached
on disk. Each has a slow reference it is tested against (highway-env's lanes and polygon test, a pure-Python
ray caster).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from optima.sim.geometry import SEGMENT_CIRCLE


@njit(cache=True, inline="always")
def _wrap_to_pi(x):
    return ((x + math.pi) % (2.0 * math.pi)) - math.pi


@njit(cache=True, inline="always")
def _segment_heading(seg, local):
    """The lane's heading at longitudinal coordinate `local` of one segment, continued past its ends as
    highway-env's `heading_at` continues a straight or circular lane."""
    if seg[0] == SEGMENT_CIRCLE:
        return seg[5] * local / seg[3] + seg[4] + math.pi / 2 * seg[5]
    return math.atan2(seg[4], seg[3])


@njit(cache=True, inline="always")
def _segment_point(seg, local):
    """World position at longitudinal coordinate `local` of one segment, lateral 0, continued past its ends."""
    if seg[0] == SEGMENT_CIRCLE:
        phi = seg[5] * local / seg[3] + seg[4]
        return seg[1] + seg[3] * math.cos(phi), seg[2] + seg[3] * math.sin(phi)
    return seg[1] + local * seg[3], seg[2] + local * seg[4]


@njit(cache=True, inline="always")
def _route_segment(segs, s):
    """(segment index, coordinate on it) of route coordinate s: past a segment's end onto the next one, past
    the last one's end along its continuation."""
    k = 0
    while k < segs.shape[0] - 1 and s > segs[k, 7] + segs[k, 6]:
        k += 1
    return k, s - segs[k, 7]


@njit(cache=True, inline="always")
def _segment_local(seg, x, y):
    """(longitudinal, lateral, heading) of a point on one segment, as highway-env's lanes compute them."""
    if seg[0] == SEGMENT_CIRCLE:
        cx, cy, radius, phase0, direction = seg[1], seg[2], seg[3], seg[4], seg[5]
        dx, dy = x - cx, y - cy
        phi = math.atan2(dy, dx)
        phi = phase0 + _wrap_to_pi(phi - phase0)
        r = math.sqrt(dx * dx + dy * dy)
        s = direction * (phi - phase0) * radius
        lat = direction * (radius - r)
        return s, lat, _segment_heading(seg, s)
    dx, dy = x - seg[1], y - seg[2]
    ux, uy = seg[3], seg[4]
    return dx * ux + dy * uy, -dx * uy + dy * ux, _segment_heading(seg, 0.0)


@njit(cache=True)
def route_coordinates(x, y, route, segments, out_s, out_lat, out_heading, out_segment):
    """Project points on their routes: route coordinate s, lateral offset (left +), lane heading, segment.

    The segment is the route lane nearest to the point by highway-env's `AbstractLane.distance`.
    """
    for m in range(x.shape[0]):
        segs = segments[route[m]]
        best = 1e300
        for k in range(segs.shape[0]):
            s, lat, heading = _segment_local(segs[k], x[m], y[m])
            length = segs[k, 6]
            dist = abs(lat) + max(s - length, 0.0) + max(-s, 0.0)
            if dist < best:
                best = dist
                out_s[m] = segs[k, 7] + s
                out_lat[m] = lat
                out_heading[m] = heading
                out_segment[m] = k


@njit(cache=True)
def route_points(route, s_query, segments, route_length, out_x, out_y):
    """World position of route coordinates s_query[m, j] (lateral 0), clamped to the route's ends."""
    for m in range(route.shape[0]):
        segs = segments[route[m]]
        for j in range(s_query.shape[1]):
            k, local = _route_segment(segs, min(max(s_query[m, j], 0.0), route_length[route[m]]))
            out_x[m, j], out_y[m, j] = _segment_point(segs[k], local)


ATAN2_ERROR = 2.5e-4
"""Bound on |atan2_approx - atan2| [rad] (tests/test_lidar.py checks it); the lidar's sectors are widened by
more than this, so the approximation only decides which beams are cast, never a distance."""


@njit(cache=True, inline="always")
def atan2_approx(y, x):
    """atan2 from a cubic-in-a^2 minimax fit of atan on [0, 1] and octant symmetry (within ATAN2_ERROR).
    Selects rather than branches, so that a loop calling it vectorizes; atan2_approx(0, 0) = 0."""
    ax, ay = abs(x), abs(y)
    a = min(ax, ay) / max(max(ax, ay), 1e-300)
    s = a * a
    r = ((-0.0464964749 * s + 0.15931422) * s - 0.327622764) * s * a + a
    r = 0.5 * math.pi - r if ay > ax else r
    r = math.pi - r if x < 0.0 else r
    return -r if y < 0.0 else r


@njit(cache=True, error_model="numpy")
def lidar(x, y, heading, solid, observe, length, width, beams, max_range, out):
    """Exact ray casts: out[e, i, k] = distance to the nearest solid other box along beam k, else max_range.

    Beam k points at heading + k * 2 pi / beams; a beam starting inside a box reads 0. Only the beams within
    each box's bounding-circle sector are cast (slab method in the box's frame). The sector is bounded from
    outside, cheaply (tan(asin z) >= asin z, atan2_approx, a margin): an extra beam cast misses the box.
    Both loops are branch-free so that they vectorize: the sectors of all boxes first, then the casts of each
    box's sector (the numpy error model: a beam parallel to a face divides by zero into an infinite slab).
    """
    num_envs, num_vehicles = x.shape
    step = 2.0 * math.pi / beams
    inv_step = beams / (2.0 * math.pi)
    half_length, half_width = 0.5 * length, 0.5 * width
    half_diag2 = half_length * half_length + half_width * half_width
    half_diag = math.sqrt(half_diag2)
    reach2 = (max_range + half_diag) ** 2
    margin = 4.0 * ATAN2_ERROR
    beam_cos = np.cos(np.arange(beams) * step)
    beam_sin = np.sin(np.arange(beams) * step)
    cos_h, sin_h = np.empty(num_vehicles), np.empty(num_vehicles)
    ux, uy = np.empty(beams), np.empty(beams)
    box_px, box_py = np.empty(num_vehicles), np.empty(num_vehicles)  # the observer in each box's frame
    first_beam, last_beam = np.empty(num_vehicles, np.int64), np.empty(num_vehicles, np.int64)
    inside = np.empty(num_vehicles, np.bool_)
    for e in range(num_envs):
        for j in range(num_vehicles):
            cos_h[j], sin_h[j] = math.cos(heading[e, j]), math.sin(heading[e, j])
        for i in range(num_vehicles):
            row = out[e, i]
            for k in range(beams):
                row[k] = max_range
            if not observe[e, i]:
                continue
            ox, oy = x[e, i], y[e, i]
            co, so = cos_h[i], sin_h[i]
            for k in range(beams):  # the beams in the world frame
                ux[k] = co * beam_cos[k] - so * beam_sin[k]
                uy[k] = so * beam_cos[k] + co * beam_sin[k]
            for j in range(num_vehicles):
                dx, dy = x[e, j] - ox, y[e, j] - oy
                dist2 = dx * dx + dy * dy
                c, s = cos_h[j], sin_h[j]
                px, py = -(c * dx + s * dy), -(-s * dx + c * dy)
                box_px[j], box_py[j] = px, py
                cast = (j != i) & solid[e, j] & (dist2 <= reach2)
                inside[j] = cast & (abs(px) <= half_length) & (abs(py) <= half_width)
                # a box whose bounding circle holds the observer can span more than 180 degrees: cast all
                spread = min(half_diag / math.sqrt(max(dist2 - half_diag2, 1e-300)) + margin, math.pi)
                spread = spread if dist2 > 1.0001 * half_diag2 else math.pi
                centre = atan2_approx(-so * dx + co * dy, co * dx + so * dy)  # in the observer's frame
                first_beam[j] = int(math.ceil((centre - spread) * inv_step)) if cast else 1
                last_beam[j] = int(math.floor((centre + spread) * inv_step)) if cast else 0
            if inside.any():
                for k in range(beams):
                    row[k] = 0.0
                continue
            for j in range(num_vehicles):
                first, last = first_beam[j], last_beam[j]
                if first > last:
                    continue
                if first < 0:
                    first += beams
                    last += beams
                c, s = cos_h[j], sin_h[j]
                px, py = box_px[j], box_py[j]
                x_low, x_high = -half_length - px, half_length - px
                y_low, y_high = -half_width - py, half_width - py
                for part in range(2):  # the sector's beams up to the last, then those past it (wrapped)
                    lo, hi = (first, min(last, beams - 1)) if part == 0 else (0, last - beams)
                    for k in range(lo, hi + 1):
                        rx, ry = c * ux[k] + s * uy[k], -s * ux[k] + c * uy[k]  # the beam in the box's frame
                        t1, t2 = x_low / rx, x_high / rx
                        t3, t4 = y_low / ry, y_high / ry
                        t_in = max(min(t1, t2), min(t3, t4))
                        t_out = min(max(t1, t2), max(t3, t4))
                        row[k] = min(row[k], t_in if t_in <= t_out and t_out >= 0.0 else math.inf)


@njit(cache=True, inline="always")
def _penetration(ax, ay, ah, bx, by, bh, half_length, half_width):
    """Depth and unit normal (pointing from a to b) of the minimum translation vector of two equal oriented
    boxes (separating-axis test); depth < 0 when they are apart (touching is depth 0)."""
    return _penetration_cs(ax, ay, math.cos(ah), math.sin(ah), bx, by, math.cos(bh), math.sin(bh), half_length,
                           half_width)


@njit(cache=True, inline="always")
def _penetration_cs(ax, ay, ca, sa, bx, by, cb, sb, half_length, half_width):
    """_penetration from the headings' cosines and sines (the kernels compute them once per vehicle)."""
    dx, dy = bx - ax, by - ay
    best, nx, ny = math.inf, 0.0, 0.0
    for axis in range(4):
        if axis == 0:
            ux, uy = ca, sa
        elif axis == 1:
            ux, uy = -sa, ca
        elif axis == 2:
            ux, uy = cb, sb
        else:
            ux, uy = -sb, cb
        ra = half_length * abs(ux * ca + uy * sa) + half_width * abs(-ux * sa + uy * ca)
        rb = half_length * abs(ux * cb + uy * sb) + half_width * abs(-ux * sb + uy * cb)
        d = dx * ux + dy * uy
        overlap = ra + rb - abs(d)
        if overlap < 0.0:
            return -1.0, 0.0, 0.0
        if overlap < best:
            sign = 1.0 if d >= 0.0 else -1.0
            best, nx, ny = overlap, sign * ux, sign * uy
    return best, nx, ny


@njit(cache=True, inline="always")
def boxes_overlap(ax, ay, ah, bx, by, bh, half_length, half_width):
    """Separating-axis test of two equal oriented boxes; touching counts as overlap (as in highway-env)."""
    return _penetration(ax, ay, ah, bx, by, bh, half_length, half_width)[0] >= 0.0


@njit(cache=True)
def pairwise(x, y, heading, solid, length, width, out_contact, out_distance):
    """Centre distances between solid vehicles (inf otherwise) and their box contacts."""
    num_envs, num_vehicles = x.shape
    half_length, half_width = 0.5 * length, 0.5 * width
    reach = math.sqrt(length * length + width * width)
    cos_h, sin_h = np.empty(num_vehicles), np.empty(num_vehicles)
    for e in range(num_envs):
        for j in range(num_vehicles):
            cos_h[j], sin_h[j] = math.cos(heading[e, j]), math.sin(heading[e, j])
        for i in range(num_vehicles):
            out_distance[e, i, i] = math.inf
            out_contact[e, i, i] = False
            for j in range(i + 1, num_vehicles):
                touching = False
                dist = math.inf
                if solid[e, i] and solid[e, j]:
                    dx, dy = x[e, j] - x[e, i], y[e, j] - y[e, i]
                    dist = math.sqrt(dx * dx + dy * dy)
                    if dist <= reach:
                        touching = _penetration_cs(x[e, i], y[e, i], cos_h[i], sin_h[i], x[e, j], y[e, j],
                                                   cos_h[j], sin_h[j], half_length, half_width)[0] >= 0.0
                out_distance[e, i, j] = out_distance[e, j, i] = dist
                out_contact[e, i, j] = out_contact[e, j, i] = touching


@njit(cache=True)
def nearest_neighbours(distance, present, radius, out_index):
    """Indices of the k nearest other present vehicles within radius of each present one, nearest first (ties
    in index order), -1 padded (all -1 for an absent one)."""
    num_envs, num_vehicles, k_max = out_index.shape
    best_d, best_j = np.empty(k_max), np.empty(k_max, np.int64)  # the k best so far, sorted
    for e in range(num_envs):
        for i in range(num_vehicles):
            row = distance[e, i]
            count = 0
            for j in range(num_vehicles if present[e, i] else 0):
                d = row[j]
                if not present[e, j] or d > radius or (count == k_max and d >= best_d[k_max - 1]):
                    continue
                pos = count if count < k_max else k_max - 1  # a full list drops its last
                while pos > 0 and best_d[pos - 1] > d:
                    best_d[pos], best_j[pos] = best_d[pos - 1], best_j[pos - 1]
                    pos -= 1
                best_d[pos], best_j[pos] = d, j
                if count < k_max:
                    count += 1
            for k in range(k_max):
                out_index[e, i, k] = best_j[k] if k < count else -1


@njit(cache=True)
def neighbour_features(index, x, y, heading, speed, radius, max_speed, out):
    """Relative states of the neighbours in index[E, N, k] (-1 = none) in each agent's frame, [E, N, k, 7].

    Same layout as optima.sim.obs.build_neighbours (the numpy reference it is tested against).
    """
    num_envs, num_vehicles, k_max = index.shape
    cos_h, sin_h = np.empty(num_vehicles), np.empty(num_vehicles)
    for e in range(num_envs):
        for j in range(num_vehicles):
            cos_h[j], sin_h[j] = math.cos(heading[e, j]), math.sin(heading[e, j])
        for i in range(num_vehicles):
            c, s = cos_h[i], sin_h[i]
            vx, vy = speed[e, i] * c, speed[e, i] * s
            for k in range(k_max):
                j = index[e, i, k]
                row = out[e, i, k]
                if j < 0:
                    for f in range(row.shape[0]):
                        row[f] = 0.0
                    continue
                dx, dy = x[e, j] - x[e, i], y[e, j] - y[e, i]
                cj, sj = cos_h[j], sin_h[j]
                dvx, dvy = speed[e, j] * cj - vx, speed[e, j] * sj - vy
                row[0] = (c * dx + s * dy) / radius
                row[1] = (-s * dx + c * dy) / radius
                row[2] = (c * dvx + s * dvy) / max_speed
                row[3] = (-s * dvx + c * dvy) / max_speed
                row[4] = cj * c + sj * s  # cos(h_j - h_i)
                row[5] = sj * c - cj * s  # sin(h_j - h_i)
                row[6] = 1.0


@njit(cache=True)
def off_road(x, y, heading, present, length, width, params, out):
    """True where any corner of a present vehicle lies outside the drivable area.

    Drivable: the four arms (|lateral| <= road half width, out to arm_end) and the intersection box less
    a kerb disc of corner_radius at each of its corners.
    """
    half_width_road, box, kerb, arm_end = params[0], params[1], params[2], params[3]
    half_length, half_width = 0.5 * length, 0.5 * width
    num_envs, num_vehicles = x.shape
    for e in range(num_envs):
        for i in range(num_vehicles):
            out[e, i] = False
            if not present[e, i]:
                continue
            c, s = math.cos(heading[e, i]), math.sin(heading[e, i])
            for corner in range(4):
                sl = half_length if corner < 2 else -half_length
                sw = half_width if corner % 2 == 0 else -half_width
                px = abs(x[e, i] + c * sl - s * sw)
                py = abs(y[e, i] + s * sl + c * sw)
                on_arm = (px <= half_width_road and py <= arm_end) or (py <= half_width_road and px <= arm_end)
                in_box = px <= box and py <= box and (box - px) ** 2 + (box - py) ** 2 >= kerb * kerb
                if not (on_arm or in_box):
                    out[e, i] = True
                    break


CONTACT_LIST_SLACK = 1.0
"""[m] resolve_contacts lists the pairs within reach plus this in a full pass and tests only those in the next
passes while no two vehicles can have closed the slack (each moved less than half of it since the list)."""


@njit(cache=True, inline="always")
def _contact(xi, yi, ci, si, vi, xj, yj, cj, sj, vj, half_length, half_width, restitution, friction, skin):
    """One pair's contact: (push, normal x, normal y, new speed i, new speed j), push < 0 when apart. Scalars
    only, so that it inlines into the passes of resolve_contacts."""
    depth, nx, ny = _penetration_cs(xi, yi, ci, si, xj, yj, cj, sj, half_length, half_width)
    if depth < 0.0:
        return -1.0, 0.0, 0.0, vi, vj
    vix, viy = vi * ci, vi * si
    vjx, vjy = vj * cj, vj * sj
    vn = (vjx - vix) * nx + (vjy - viy) * ny
    if vn < 0.0:  # approaching (a separating pair keeps its speeds)
        jn = -(1.0 + restitution) * vn * 0.5
        tx, ty = -ny, nx
        jt = -0.5 * ((vjx - vix) * tx + (vjy - viy) * ty)
        limit = friction * jn
        jt = min(max(jt, -limit), limit)
        px, py = jn * nx + jt * tx, jn * ny + jt * ty
        vi = (vix - px) * ci + (viy - py) * si
        vj = (vjx + px) * cj + (vjy + py) * sj
    return 0.5 * (depth + skin), nx, ny, vi, vj


@njit(cache=True, inline="always")
def _apply_contact(x, y, speed, touched, e, i, j, push, nx, ny, vi, vj):
    """Write one resolved contact (from _contact) into the state."""
    touched[e, i, j] = True
    touched[e, j, i] = True
    x[e, i] -= nx * push
    y[e, i] -= ny * push
    x[e, j] += nx * push
    y[e, j] += ny * push
    speed[e, i] = vi
    speed[e, j] = vj


@njit(cache=True, inline="always")
def _resolve_pair(x, y, speed, touched, cos_h, sin_h, e, i, j, half_length, half_width, restitution, friction, skin):
    """Vehicles i and j of environment e: their contact, applied when they touch; its push (< 0: none)."""
    push, nx, ny, vi, vj = _contact(x[e, i], y[e, i], cos_h[i], sin_h[i], speed[e, i], x[e, j], y[e, j], cos_h[j],
                                    sin_h[j], speed[e, j], half_length, half_width, restitution, friction, skin)
    if push >= 0.0:
        _apply_contact(x, y, speed, touched, e, i, j, push, nx, ny, vi, vj)
    return push


@njit(cache=True)
def resolve_contacts(x, y, heading, speed, solid, length, width, restitution, friction, iterations, skin,
                     touched):
    """Rigid contacts between solid vehicles, in place: every overlapping pair is separated along the minimum
    translation vector (half each, plus `skin`), and an approaching pair exchanges an impulse along the contact
    normal (restitution) and a Coulomb-limited one along the tangent (friction), equal masses; each vehicle
    keeps the part of its new velocity along its heading (the bicycle model's longitudinal speed). Passes
    repeat until no pair overlaps or `iterations` is reached, so a push cannot leave a vehicle inside a third.
    `touched[e, i, j]` is set for every pair found overlapping.

    Every pass visits the pairs in the same order (i < j); one that tests only the listed pairs (see
    CONTACT_LIST_SLACK) skips only pairs a full pass would find out of reach, so the result is the same."""
    num_envs, num_vehicles = x.shape
    half_length, half_width = 0.5 * length, 0.5 * width
    reach2 = length * length + width * width
    list2 = (math.sqrt(reach2) + CONTACT_LIST_SLACK) ** 2
    cos_h, sin_h = np.empty(num_vehicles), np.empty(num_vehicles)  # headings do not change here
    shift = np.empty(num_vehicles)  # how far each vehicle was pushed since the list was made
    pair_i = np.empty(num_vehicles * num_vehicles, np.int64)
    pair_j = np.empty(num_vehicles * num_vehicles, np.int64)
    for e in range(num_envs):
        for j in range(num_vehicles):
            cos_h[j], sin_h[j] = math.cos(heading[e, j]), math.sin(heading[e, j])
        listed = False  # pair_i/pair_j hold every pair a full pass could find in reach
        count = 0
        for _ in range(iterations):
            moved = building = False
            resume_i, resume_j = num_vehicles, num_vehicles  # the rest of the pass, as a full scan
            if listed:
                for p in range(count):
                    i, j = pair_i[p], pair_j[p]
                    dx, dy = x[e, j] - x[e, i], y[e, j] - y[e, i]
                    if dx * dx + dy * dy > reach2:
                        continue
                    push = _resolve_pair(x, y, speed, touched, cos_h, sin_h, e, i, j, half_length, half_width,
                                         restitution, friction, skin)
                    if push < 0.0:
                        continue
                    moved = True
                    shift[i] += push
                    shift[j] += push
                    if 2.0 * max(shift[i], shift[j]) > CONTACT_LIST_SLACK:
                        listed = False
                        resume_i, resume_j = i, j + 1
                        break
            else:
                building = listed = True
                resume_i, resume_j = 0, 1
                count = 0
                for k in range(num_vehicles):
                    shift[k] = 0.0
            for i in range(resume_i, num_vehicles):
                if not solid[e, i]:
                    continue
                for j in range(resume_j if i == resume_i else i + 1, num_vehicles):
                    if not solid[e, j]:
                        continue
                    dx, dy = x[e, j] - x[e, i], y[e, j] - y[e, i]
                    dist2 = dx * dx + dy * dy
                    if building and dist2 <= list2:
                        pair_i[count], pair_j[count] = i, j
                        count += 1
                    if dist2 > reach2:
                        continue
                    push = _resolve_pair(x, y, speed, touched, cos_h, sin_h, e, i, j, half_length, half_width,
                                         restitution, friction, skin)
                    if push < 0.0:
                        continue
                    moved = True
                    if building:
                        shift[i] += push
                        shift[j] += push
                        if 2.0 * max(shift[i], shift[j]) > CONTACT_LIST_SLACK:
                            listed = False
            if not moved:
                break


@njit(cache=True)
def contact_pairs(contact, acted):
    """(e, i, j) of every touching pair i < j with at least one of the two acting, in row-major order: what
    np.nonzero(np.triu(contact, 1)) filtered by acted[e, i] | acted[e, j] lists (the reference it is tested
    against), without the [E, N, N] temporaries."""
    num_envs, num_vehicles = acted.shape
    found = np.empty((3, num_envs * num_vehicles * (num_vehicles - 1) // 2), np.int64)
    count = 0
    for e in range(num_envs):
        for i in range(num_vehicles):
            for j in range(i + 1, num_vehicles):
                if contact[e, i, j] and (acted[e, i] or acted[e, j]):
                    found[0, count], found[1, count], found[2, count] = e, i, j
                    count += 1
    return found[0, :count], found[1, :count], found[2, :count]
