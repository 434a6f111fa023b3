"""Geometry helpers in float64: closest point on a triangle with its Voronoi region.

Region codes returned by `closest_point_triangle` (vertices a, b, c = v0, v1, v2):
0 face interior; 1 edge v0-v1; 2 edge v1-v2; 3 edge v2-v0; 4 vertex v0; 5 vertex v1; 6 vertex v2.
The edge numbering matches `warpdem.mesh.TriMesh.tri_edges` (local edge k joins v_k and v_(k+1)).
"""

import warp as wp

REGION_FACE = wp.constant(0)
REGION_EDGE0 = wp.constant(1)
REGION_VERTEX0 = wp.constant(4)


@wp.func
def closest_point_triangle(p: wp.vec3d, a: wp.vec3d, b: wp.vec3d, c: wp.vec3d):
    """Closest point of triangle abc to p and its region code (Ericson, Real-Time Collision
    Detection, 5.1.5), in float64 so that nanometre overlaps 0.2 m from the origin survive."""
    ab = b - a
    ac = c - a
    ap = p - a
    d1 = wp.dot(ab, ap)
    d2 = wp.dot(ac, ap)
    if d1 <= wp.float64(0.0) and d2 <= wp.float64(0.0):
        return a, 4
    bp = p - b
    d3 = wp.dot(ab, bp)
    d4 = wp.dot(ac, bp)
    if d3 >= wp.float64(0.0) and d4 <= d3:
        return b, 5
    vc = d1 * d4 - d3 * d2
    if vc <= wp.float64(0.0) and d1 >= wp.float64(0.0) and d3 <= wp.float64(0.0):
        return a + ab * (d1 / (d1 - d3)), 1
    cp = p - c
    d5 = wp.dot(ab, cp)
    d6 = wp.dot(ac, cp)
    if d6 >= wp.float64(0.0) and d5 <= d6:
        return c, 6
    vb = d5 * d2 - d1 * d6
    if vb <= wp.float64(0.0) and d2 >= wp.float64(0.0) and d6 <= wp.float64(0.0):
        return a + ac * (d2 / (d2 - d6)), 3
    va = d3 * d6 - d5 * d4
    if va <= wp.float64(0.0) and (d4 - d3) >= wp.float64(0.0) and (d5 - d6) >= wp.float64(0.0):
        return b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6))), 2
    denom = wp.float64(1.0) / (va + vb + vc)
    v = vb * denom
    w = vc * denom
    return a + ab * v + ac * w, 0


@wp.func
def rotate_about_axis(v: wp.vec3d, axis: wp.vec3d, angle: wp.float64):
    """Rodrigues rotation of v by angle [rad] about the unit vector axis."""
    ca = wp.cos(angle)
    sa = wp.sin(angle)
    return v * ca + wp.cross(axis, v) * sa + axis * (wp.dot(axis, v) * (wp.float64(1.0) - ca))
