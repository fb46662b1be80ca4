#!/usr/bin/env python3
"""Generate assets/sites/neuweiler.toml, roundview's geometry of the Neuweiler roundabout.

The zone polygons of the method's authors were never published, so roundview defines its own
geometry from the published facts (ROUND_FORMAT.md): the ring centre and radii, the 12 entry and
exit reference points, the sector boundaries and the arms. This script turns those facts into
lane centrelines and zone polygons and writes them as data; roundview reads only the TOML.

Run from the repository root:  python3 tools/make_neuweiler_site.py > assets/sites/neuweiler.toml
Pure Python (no third-party packages), deterministic output.
"""
import math

CENTER = (80.976, -46.940)
RING_INNER_M = 15.0
RING_LANE_WIDTH_M = 4.65
RING_OUTER_M = RING_INNER_M + 2 * RING_LANE_WIDTH_M
# Angles (deg, counter-clockwise from +x) of the 8 sector boundaries, sector k spans
# [BOUNDARIES[k-1], BOUNDARIES[k]) going counter-clockwise, with sector 1 = N exit.
SECTOR_START_DEG = {1: 21.0, 2: 61.0, 3: 112.5, 4: 162.5, 5: 203.5, 6: 245.0, 7: 293.5, 8: 342.0}

REFERENCE_POINTS = {
    1: (73.4, -70.3), 2: (78.1, -71.3), 3: (106.4, -51.2), 4: (107.1, -46.8),
    6: (90.2, -22.9), 7: (85.3, -21.8), 9: (57.5, -42.3), 10: (57.1, -47.5),
    12: (66.2, -66.0), 13: (103.0, -60.0), 14: (98.6, -27.7), 15: (59.9, -35.0),
}

# Arms in counter-clockwise order. axis: outward direction of the arm (deg).
ARMS = [
    # name, axis, exit lane, (left entry lane, right entry lane), exit sector, entry sector
    ("S", 245.0, 12, (1, 2), 5, 6),
    ("E", 342.0, 13, (3, 4), 7, 8),
    ("N", 61.0, 14, (6, 7), 1, 2),
    ("W", 162.0, 15, (9, 10), 3, 4),
]
# Lateral offsets (m, + to the counter-clockwise side of the arm axis) far from the ring.
EXIT_OFFSET_FAR = -2.6
ENTRY_OFFSET_FAR = (1.9, 5.4)
BYPASS_OFFSET_FAR = 9.4
BYPASS_RADIUS_M = 34.0
LANE_WIDTH_M = 3.5
# Right-turn bypasses: from arm to the next arm counter-clockwise, with their zone id. The
# method's zone ids name three bypasses (5, 8, 11); the fourth (S -> E) is zone 200, which
# the method excludes just like the bypasses.
BYPASSES = [("S", "E", 200), ("E", "N", 5), ("N", "W", 8), ("W", "S", 11)]

IMAGE_W, IMAGE_H = 1544, 936
ORTHO_PX_TO_METER = 0.0101362
DOWNSCALE = 10
VIEW_W_M = IMAGE_W * ORTHO_PX_TO_METER * DOWNSCALE
VIEW_H_M = IMAGE_H * ORTHO_PX_TO_METER * DOWNSCALE
CROSSING_OFFSET_M = 8.5  # zebra crossings lie this far out from the ring's outer edge
# Lateral offsets of their kerbs from the arm axis: wide enough that a crossing spans the
# bypass that arrives on the exit side (about -13.7 m) and the one that leaves on the entry
# side (about +15.3 m), so the footways beyond the kerbs never run over a carriageway.
CROSSING_KERBS_M = (-18.0, 21.0)
STRAIGHT_UNTIL_M = 44.0  # lanes run straight (parallel to the axis) beyond this distance


def rot(deg):
    a = math.radians(deg)
    return (math.cos(a), math.sin(a))


def add(p, q, s=1.0):
    return (p[0] + s * q[0], p[1] + s * q[1])


def sub(p, q):
    return (p[0] - q[0], p[1] - q[1])


def norm(v):
    n = math.hypot(v[0], v[1])
    return (v[0] / n, v[1] / n)


def perp(v):
    return (-v[1], v[0])


def polar(deg, r):
    return add(CENTER, rot(deg), r)


def angle_of(p):
    return math.degrees(math.atan2(p[1] - CENTER[1], p[0] - CENTER[0])) % 360.0


def view_exit_distance(axis_deg, offset):
    """Distance along the arm axis at which a lane leaves the image, plus a margin."""
    d = rot(axis_deg)
    n = perp(d)
    u = 20.0
    while True:
        p = add(add(CENTER, d, u), n, offset)
        if not (0.0 <= p[0] <= VIEW_W_M and -VIEW_H_M <= p[1] <= 0.0):
            return u + 6.0
        u += 0.5


def bezier(p0, p1, p2, p3, t):
    a = (1 - t) ** 3
    b = 3 * (1 - t) ** 2 * t
    c = 3 * (1 - t) * t * t
    d = t ** 3
    return (a * p0[0] + b * p1[0] + c * p2[0] + d * p3[0], a * p0[1] + b * p1[1] + c * p2[1] + d * p3[1])


def resample(points, step):
    """Resample a polyline at a constant arc-length step (keeps both ends)."""
    out = [points[0]]
    acc = 0.0
    for a, b in zip(points, points[1:]):
        seg = math.hypot(b[0] - a[0], b[1] - a[1])
        pos = step - acc
        while pos <= seg:
            t = pos / seg
            out.append((a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])))
            pos += step
        acc = seg - (pos - step)
    if math.hypot(out[-1][0] - points[-1][0], out[-1][1] - points[-1][1]) > 0.05 * step:
        out.append(points[-1])
    return out


def lane_to_ring(axis_deg, offset_far, ref, heading_at_ref_deg, samples=40):
    """Centreline from the view edge inwards to `ref`, arriving with the given heading."""
    d = rot(axis_deg)
    n = perp(d)
    u_far = view_exit_distance(axis_deg, offset_far)
    far = add(add(CENTER, d, u_far), n, offset_far)
    mid = add(add(CENTER, d, STRAIGHT_UNTIL_M), n, offset_far)
    k = 0.42 * math.hypot(mid[0] - ref[0], mid[1] - ref[1])
    h = rot(heading_at_ref_deg)
    curve = [bezier(mid, add(mid, d, -k), add(ref, h, -k), ref, i / samples) for i in range(samples + 1)]
    return [far] + curve


def entry_lane(axis, offset, ref):
    theta = angle_of(ref)
    return lane_to_ring(axis, offset, ref, theta + 130.0)


def exit_lane(axis, offset, ref):
    theta = angle_of(ref)
    inward = lane_to_ring(axis, offset, ref, theta + 45.0 + 180.0)
    return list(reversed(inward))


def chaikin(points, iterations=4):
    """Corner-cutting smoothing that keeps both end points."""
    for _ in range(iterations):
        out = [points[0]]
        for a, b in zip(points, points[1:]):
            out.append((0.75 * a[0] + 0.25 * b[0], 0.75 * a[1] + 0.25 * b[1]))
            out.append((0.25 * a[0] + 0.75 * b[0], 0.25 * a[1] + 0.75 * b[1]))
        out.append(points[-1])
        points = out
    return points


def bypass_lane(arm_from, arm_to):
    """Right-turn bypass outside the ring: from arm_from's approach to arm_to's exit lane."""
    a_from, a_to = arm_from[1], arm_to[1]
    if a_to < a_from:
        a_to += 360.0
    d_from, d_to = rot(a_from), rot(a_to)
    n_from, n_to = perp(d_from), perp(d_to)
    pts = [add(add(CENTER, d_from, view_exit_distance(a_from, BYPASS_OFFSET_FAR)), n_from, BYPASS_OFFSET_FAR)]
    pts.append(add(add(CENTER, d_from, STRAIGHT_UNTIL_M + 6.0), n_from, BYPASS_OFFSET_FAR))
    pts.append(add(add(CENTER, d_from, STRAIGHT_UNTIL_M), n_from, BYPASS_OFFSET_FAR))
    arc0, arc1 = a_from + 30.0, a_to - 30.0
    for i in range(9):
        pts.append(polar(arc0 + (arc1 - arc0) * i / 8, BYPASS_RADIUS_M))
    pts.append(add(add(CENTER, d_to, STRAIGHT_UNTIL_M), n_to, EXIT_OFFSET_FAR))
    pts.append(add(add(CENTER, d_to, STRAIGHT_UNTIL_M + 6.0), n_to, EXIT_OFFSET_FAR))
    pts.append(add(add(CENTER, d_to, view_exit_distance(a_to, EXIT_OFFSET_FAR)), n_to, EXIT_OFFSET_FAR))
    return chaikin(pts)


def offset_polyline(points, dist):
    out = []
    for i, p in enumerate(points):
        a = points[max(i - 1, 0)]
        b = points[min(i + 1, len(points) - 1)]
        t = norm(sub(b, a))
        out.append(add(p, perp(t), dist))
    return out


def strip(points, half_width_left, half_width_right):
    """Polygon of a strip around a polyline (left = counter-clockwise side of travel)."""
    left = offset_polyline(points, half_width_left)
    right = offset_polyline(points, -half_width_right)
    return left + list(reversed(right))


def clip_from_ref(points, ref, back_m):
    """The part of an inbound polyline up to `back_m` past the point nearest `ref`."""
    pts = resample(points, 0.5)
    best = min(range(len(pts)), key=lambda i: math.hypot(pts[i][0] - ref[0], pts[i][1] - ref[1]))
    extra = int(back_m / 0.5)
    end = min(best + extra, len(pts) - 1)
    tail = pts[:end + 1]
    if end == len(pts) - 1:
        # Extend straight beyond the reference point towards the ring.
        t = norm(sub(pts[-1], pts[-2]))
        tail = tail + [add(pts[-1], t, back_m)]
    return tail


def annular_sector(r0, r1, a0, a1, step_deg=2.0):
    if a1 < a0:
        a1 += 360.0
    n = max(2, int(math.ceil((a1 - a0) / step_deg)))
    outer = [polar(a0 + (a1 - a0) * i / n, r1) for i in range(n + 1)]
    inner = [polar(a0 + (a1 - a0) * i / n, r0) for i in reversed(range(n + 1))]
    return outer + inner


def fmt_pts(points):
    return "[" + ", ".join(f"[{x:.3f}, {y:.3f}]" for x, y in points) + "]"


def main():
    arms = {a[0]: a for a in ARMS}
    out = []
    w = out.append
    w("# The Neuweiler roundabout (RounD location 0) as roundview sees it.")
    w("# Generated by tools/make_neuweiler_site.py from the facts in ROUND_FORMAT.md; edit the")
    w("# script, not this file. Coordinates are RounD's local metric frame (x east, y north,")
    w("# origin at the background image's top-left pixel).")
    w("#")
    w("# Choices roundview makes where the method's authors published nothing:")
    w("# - ring zones 101..108 are the OUTER circulating lane, 111..118 the INNER one;")
    w("# - the zone polygons below (the authors' were never published);")
    w("# - the right-turn bypass S -> E has zone 200 (the method names only three bypass")
    w("#   zones, 5 = E -> N, 8 = N -> W, 11 = W -> S); 200 also covers the central island.")
    w("# - latitude/longitude are an approximate anchor, not surveyed; the UTM origin (zone 32U)")
    w("#   puts the ring centre at that latitude/longitude.")
    w("")
    w('name = "Neuweiler"')
    w("location_id = 0")
    w("speed_limit_mps = 13.8889")
    w("lat_location_deg = 50.765839")
    w("lon_location_deg = 6.090638")
    w("x_utm_origin_m = 294762.0")
    w("y_utm_origin_m = 5627868.8")
    w("")
    w("[image]")
    w(f"width_px = {IMAGE_W}")
    w(f"height_px = {IMAGE_H}")
    w(f"ortho_px_to_meter = {ORTHO_PX_TO_METER}")
    w(f"downscale = {DOWNSCALE}")
    w("")
    w("[ring]")
    w(f"center_m = [{CENTER[0]}, {CENTER[1]}]")
    w(f"inner_radius_m = {RING_INNER_M}")
    w(f"lane_width_m = {RING_LANE_WIDTH_M}")
    w("outer_lane_zone_base = 100")
    w("inner_lane_zone_base = 110")
    w("# Counter-clockwise start angle (deg) of each sector; a sector ends where the next begins.")
    w("sector_start_deg = [" + ", ".join(f"{SECTOR_START_DEG[k]}" for k in range(1, 9)) + "]")
    w("")

    lanes = {}
    for name, axis, exit_id, (left, right), exit_sector, entry_sector in ARMS:
        lanes[left] = ("entry", name, entry_lane(axis, ENTRY_OFFSET_FAR[0], REFERENCE_POINTS[left]))
        lanes[right] = ("entry", name, entry_lane(axis, ENTRY_OFFSET_FAR[1], REFERENCE_POINTS[right]))
        lanes[exit_id] = ("exit", name, exit_lane(axis, EXIT_OFFSET_FAR, REFERENCE_POINTS[exit_id]))
        w("[[arms]]")
        w(f'name = "{name}"')
        w(f"axis_deg = {axis}")
        w(f"exit_lane = {exit_id}")
        w(f"entry_lanes = [{left}, {right}]")
        w(f"exit_sector = {exit_sector}")
        w(f"entry_sector = {entry_sector}")
        w("")
    bypass_lanes = {}
    for src, dst, zone in BYPASSES:
        bypass_lanes[(src, dst)] = (zone, bypass_lane(arms[src], arms[dst]))

    w("# Lane centrelines in the direction of travel: entries end at their reference point at")
    w("# the ring, exits start at theirs; bypasses run from one arm's approach to the next arm's")
    w("# exit lane.")
    for lane_id in sorted(lanes):
        kind, arm, pts = lanes[lane_id]
        w("[[lanes]]")
        w(f"zone = {lane_id}")
        w(f'kind = "{kind}"')
        w(f'arm = "{arm}"')
        w(f"width_m = {LANE_WIDTH_M}")
        w(f"centerline_m = {fmt_pts(resample(pts, 1.0))}")
        w("")
    for (src, dst), (zone, pts) in bypass_lanes.items():
        w("[[lanes]]")
        w(f"zone = {zone}")
        w('kind = "bypass"')
        w(f'arm = "{src}"')
        w(f'to_arm = "{dst}"')
        w(f"width_m = {LANE_WIDTH_M}")
        w(f"centerline_m = {fmt_pts(resample(pts, 1.0))}")
        w("")

    w("# Zebra crossings, kerb to kerb, over each arm (exit, entry lanes and bypass).")
    for name, axis, *_ in ARMS:
        d, n = rot(axis), perp(rot(axis))
        u = RING_OUTER_M + CROSSING_OFFSET_M
        a = add(add(CENTER, d, u), n, CROSSING_KERBS_M[0])
        b = add(add(CENTER, d, u), n, CROSSING_KERBS_M[1])
        w("[[crossings]]")
        w(f'arm = "{name}"')
        w(f"from_m = [{a[0]:.3f}, {a[1]:.3f}]")
        w(f"to_m = [{b[0]:.3f}, {b[1]:.3f}]")
        w("")

    w("# Reference points of the entry and exit lanes, where the method trims tracks.")
    for lane_id in sorted(REFERENCE_POINTS):
        x, y = REFERENCE_POINTS[lane_id]
        w("[[reference_points]]")
        w(f"lane = {lane_id}")
        w(f"point_m = [{x}, {y}]")
        w("")

    w("# The method's 8 location classes: a ring sector (both lanes) with its entry or exit arm.")
    sector_lanes = {}
    for name, axis, exit_id, (left, right), exit_sector, entry_sector in ARMS:
        sector_lanes[exit_sector] = [exit_id]
        sector_lanes[entry_sector] = [left, right]
    for k in range(1, 9):
        # Class 1 is the S entry sector (6); classes follow the ring counter-clockwise.
        sector = (k + 4) % 8 + 1
        zones = [100 + sector, 110 + sector] + sector_lanes[sector]
        w("[[location_classes]]")
        w(f"class = {k}")
        w(f"zones = [{', '.join(str(z) for z in zones)}]")
        w("")
    w("# Zones, looked up in this order (the first polygon that holds a point wins).")
    # Entry lanes: split the road between the two lanes along their midline.
    for name, axis, exit_id, (left, right), _, _ in ARMS:
        l_pts = clip_from_ref(lanes[left][2], REFERENCE_POINTS[left], 0.8)
        r_pts = clip_from_ref(lanes[right][2], REFERENCE_POINTS[right], 0.8)
        n = min(len(l_pts), len(r_pts))
        l_pts = resample(l_pts, 1.0)
        r_pts = resample(r_pts, 1.0)
        # Pair by fraction of length so that the midline follows both lanes.
        m = 60
        def at(pts, f):
            i = f * (len(pts) - 1)
            j = min(int(i), len(pts) - 2)
            t = i - j
            return (pts[j][0] + t * (pts[j + 1][0] - pts[j][0]), pts[j][1] + t * (pts[j + 1][1] - pts[j][1]))
        ls = [at(l_pts, i / m) for i in range(m + 1)]
        rs = [at(r_pts, i / m) for i in range(m + 1)]
        mid = [((a[0] + b[0]) / 2, (a[1] + b[1]) / 2) for a, b in zip(ls, rs)]
        l_edge = [add(a, sub(a, c)) for a, c in zip(ls, mid)]
        r_edge = [add(b, sub(b, c)) for b, c in zip(rs, mid)]
        del n
        for lane_id, poly in ((left, l_edge + list(reversed(mid))), (right, mid + list(reversed(r_edge)))):
            w("[[zones]]")
            w(f"id = {lane_id}")
            w('kind = "entry"')
            w(f"polygon_m = {fmt_pts(poly)}")
            w("")
        ex = list(reversed(clip_from_ref(list(reversed(lanes[exit_id][2])), REFERENCE_POINTS[exit_id], 0.3)))
        ex = resample(ex, 1.0)
        w("[[zones]]")
        w(f"id = {exit_id}")
        w('kind = "exit"')
        w(f"polygon_m = {fmt_pts(strip(ex, 2.6, 2.6))}")
        w("")
    for (src, dst), (zone, pts) in bypass_lanes.items():
        # The bypass zone is the part that runs on its own, away from the approach and exit.
        pts = resample(pts, 1.0)
        own = [p for p in pts if math.hypot(p[0] - CENTER[0], p[1] - CENTER[1]) < STRAIGHT_UNTIL_M - 1.0]
        w("[[zones]]")
        w(f"id = {zone}")
        w('kind = "bypass"')
        w(f"polygon_m = {fmt_pts(strip(own, 2.2, 2.2))}")
        w("")
    for k in range(1, 9):
        a0 = SECTOR_START_DEG[k]
        a1 = SECTOR_START_DEG[k % 8 + 1]
        for zone, r0, r1 in ((100 + k, RING_INNER_M + RING_LANE_WIDTH_M, RING_OUTER_M),
                             (110 + k, RING_INNER_M, RING_INNER_M + RING_LANE_WIDTH_M)):
            w("[[zones]]")
            w(f"id = {zone}")
            w('kind = "ring"')
            w(f"polygon_m = {fmt_pts(annular_sector(r0, r1, a0, a1))}")
            w("")
    w("[[zones]]")
    w("id = 200")
    w('kind = "other"')
    w(f"polygon_m = {fmt_pts([polar(a, RING_INNER_M) for a in range(0, 360, 4)])}")
    print("\n".join(out))


if __name__ == "__main__":
    main()
