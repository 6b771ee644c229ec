"""Independent float64 NumPy references for the geometry tests (parametric form, with division)."""
import numpy as np


def cast_rays_ref(origin, angles, segments, mask, max_range):
    """Nearest hit along each ray, solving o + t d = a + s (b - a) for every (ray, segment).

    Semantics for degenerate cases: parallel rays miss, rays along a segment graze it (miss),
    an origin on an unmasked segment gives 0.
    """
    o = np.asarray(origin, np.float64)
    seg = np.asarray(segments, np.float64)[np.asarray(mask, bool)]
    out = np.full(len(angles), float(max_range))
    if len(seg) == 0:
        return out
    a, b = seg[:, 0], seg[:, 1]
    e = b - a
    ap = a - o
    # Origin on a segment: distance 0 everywhere.
    len2 = np.sum(e * e, -1)
    t_proj = np.clip(np.sum(-ap * e, -1) / np.where(len2 > 0, len2, 1), 0, 1)
    closest = a + t_proj[:, None] * e
    if np.any(np.linalg.norm(closest - o, axis=-1) <= 1e-12):
        return np.zeros(len(angles))
    for i, ang in enumerate(np.asarray(angles, np.float64)):
        d = np.array([np.cos(ang), np.sin(ang)])
        den = d[0] * e[:, 1] - d[1] * e[:, 0]
        ok = np.abs(den) > 1e-15
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (ap[:, 0] * e[:, 1] - ap[:, 1] * e[:, 0]) / den
            s = (ap[:, 0] * d[1] - ap[:, 1] * d[0]) / den
        hit = ok & (t >= 0) & (s >= 0) & (s <= 1)
        if np.any(hit):
            out[i] = min(float(max_range), float(np.min(t[hit])))
    return out


def grazing_margin(origin, angles, segments, mask):
    """Angular distance (rad) from each ray to the nearest unmasked segment endpoint, as seen from
    the origin: below ~1e-5 rad a float32 caster cannot tell a graze from a hit."""
    o = np.asarray(origin, np.float64)
    seg = np.asarray(segments, np.float64)[np.asarray(mask, bool)]
    pts = seg.reshape(-1, 2) - o
    ang_p = np.arctan2(pts[:, 1], pts[:, 0])
    diff = np.angle(np.exp(1j * (np.asarray(angles, np.float64)[:, None] - ang_p[None])))
    return np.min(np.abs(diff), axis=1) if len(pts) else np.full(len(angles), np.inf)


def polygon_area_ref(vertices):
    v = np.asarray(vertices, np.float64)
    x, y = v[:, 0], v[:, 1]
    return 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)


def point_segment_distance_ref(p, a, b):
    p, a, b = (np.asarray(z, np.float64) for z in (p, a, b))
    e = b - a
    len2 = e @ e
    t = 0.0 if len2 == 0 else np.clip((p - a) @ e / len2, 0, 1)
    return float(np.linalg.norm(p - (a + t * e)))


def point_in_polygon_ref(p, vertices):
    """Winding number != 0 (equal to even-odd for simple polygons)."""
    v = np.asarray(vertices, np.float64) - np.asarray(p, np.float64)
    ang = np.arctan2(v[:, 1], v[:, 0])
    d = np.angle(np.exp(1j * (np.roll(ang, -1) - ang)))
    return abs(np.sum(d)) > np.pi


def segments_intersect_ref(p0, p1, q0, q1):
    """Closed segments intersect (touching and collinear overlap included), exact in float64."""
    def orient(a, b, c):
        v = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
        return 0 if v == 0 else (1 if v > 0 else -1)

    def on_seg(a, b, c):
        return min(a[0], b[0]) <= c[0] <= max(a[0], b[0]) and min(a[1], b[1]) <= c[1] <= max(a[1], b[1])

    o1, o2, o3, o4 = orient(p0, p1, q0), orient(p0, p1, q1), orient(q0, q1, p0), orient(q0, q1, p1)
    if o1 != o2 and o3 != o4:
        return True
    return (o1 == 0 and on_seg(p0, p1, q0)) or (o2 == 0 and on_seg(p0, p1, q1)) or (
        o3 == 0 and on_seg(q0, q1, p0)) or (o4 == 0 and on_seg(q0, q1, p1))
