"""Geometry helpers in float64: closest point on a triangle with its Voronoi region.

`closest_point_triangle` returns a `types.Region` (vertices a, b, c = v0, v1, v2): the face
interior, edge v0-v1, v1-v2 or v2-v0, or vertex v0, v1 or v2. The edge numbering matches
`warpdem.engine.mesh.TriMesh.topology()["tri_edges"]` (local edge k joins v_k and v_(k+1)).
"""

import warp as wp

from .types import Region


@wp.func
def closest_point_on(p: wp.vec3d, tri: wp.vec3i, vertex_world: wp.array(dtype=wp.vec3d)):
    """`closest_point_triangle` of the mesh triangle with vertex indices tri into vertex_world [m]."""
    cp, region = closest_point_triangle(p, vertex_world[tri[0]], vertex_world[tri[1]], vertex_world[tri[2]])
    return cp, region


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
        return a, int(Region.VERTEX0)
    bp = p - b
    d3 = wp.dot(ab, bp)
    d4 = wp.dot(ac, bp)
    if d3 >= wp.float64(0.0) and d4 <= d3:
        return b, int(Region.VERTEX1)
    vc = d1 * d4 - d3 * d2
    if vc <= wp.float64(0.0) and d1 >= wp.float64(0.0) and d3 <= wp.float64(0.0):
        return a + ab * (d1 / (d1 - d3)), int(Region.EDGE0)
    cp = p - c
    d5 = wp.dot(ab, cp)
    d6 = wp.dot(ac, cp)
    if d6 >= wp.float64(0.0) and d5 <= d6:
        return c, int(Region.VERTEX2)
    vb = d5 * d2 - d1 * d6
    if vb <= wp.float64(0.0) and d2 >= wp.float64(0.0) and d6 <= wp.float64(0.0):
        return a + ac * (d2 / (d2 - d6)), int(Region.EDGE2)
    va = d3 * d6 - d5 * d4
    if va <= wp.float64(0.0) and (d4 - d3) >= wp.float64(0.0) and (d5 - d6) >= wp.float64(0.0):
        return b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6))), int(Region.EDGE1)
    denom = wp.float64(1.0) / (va + vb + vc)
    v = vb * denom
    w = vc * denom
    return a + ab * v + ac * w, int(Region.FACE)


@wp.func
def rotate_about_axis(v: wp.vec3d, axis: wp.vec3d, angle: wp.float64):
    """Rodrigues rotation of v by angle [rad] about the unit vector axis."""
    ca = wp.cos(angle)
    sa = wp.sin(angle)
    return v * ca + wp.cross(axis, v) * sa + axis * (wp.dot(axis, v) * (wp.float64(1.0) - ca))
