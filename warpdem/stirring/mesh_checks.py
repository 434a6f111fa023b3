"""A mesh stirrer (`stirrer.stl`): which points lie inside it, and what refuses one before a run.

Bead insertion and placement keep a bead's centre outside the solid and at least its radius from
the surface. The distance alone is not enough: a centre deep inside a solid stirrer is far from
its surface too. Inside and outside come from the generalised winding number (Jacobson, Kavan and
Sorkine-Hornung 2013), the sum of the solid angles of the triangles seen from the point over 4 pi:
+-1 inside a closed mesh (the sign is its orientation), 0 outside, and a smooth value near a hole
of an open one. numpy only, exact up to rounding, no ray casting.

A scenario refuses a mesh that trimesh cannot read, one that is not watertight or not
consistently oriented (the inside is not defined: beads could be placed in it or leak into it),
one whose size is more than 10 times off the container's (a file in millimetres read as metres),
and one that does not fit the container as it turns (docs/scenarios.md, "Mesh stirrers").
"""

from __future__ import annotations

import math
import os

import numpy as np

from warpdem.engine.mesh import load_mesh, mesh_distance

# numbers of one point-triangle array a chunk may hold: bounds the memory of a large mesh
_CHUNK_ELEMENTS = 1 << 18
# a mesh more than this factor larger or smaller than the container is taken for a unit mistake
UNIT_FACTOR = 10.0


def _chunk(n_triangles: int) -> int:
    return max(1, _CHUNK_ELEMENTS // max(1, n_triangles))


def mesh_winding_number(points, vertices, triangles) -> np.ndarray:
    """Generalised winding number (P,) of a triangle mesh about each point (P, 3) [m] (Van
    Oosterom and Strackee's solid angle): +-1 inside a closed mesh (sign from its orientation),
    0 outside. `points` may also be an object with a `points` attribute (an analysis grid)."""
    pts = np.ascontiguousarray(np.asarray(getattr(points, "points", points), dtype=np.float64).reshape(-1, 3))
    v = np.asarray(vertices, dtype=np.float64)
    t = np.asarray(triangles, dtype=np.int64)
    out = np.empty(len(pts))
    chunk = _chunk(len(t))
    for s in range(0, len(pts), chunk):
        p = pts[s : s + chunk, None, :]
        A, B, C = v[t[:, 0]][None] - p, v[t[:, 1]][None] - p, v[t[:, 2]][None] - p
        la, lb, lc = (np.linalg.norm(X, axis=-1) for X in (A, B, C))
        num = np.einsum("ptk,ptk->pt", A, np.cross(B, C))
        den = (
            la * lb * lc
            + np.einsum("ptk,ptk->pt", A, B) * lc
            + np.einsum("ptk,ptk->pt", A, C) * lb
            + np.einsum("ptk,ptk->pt", B, C) * la
        )
        out[s : s + chunk] = (2.0 * np.arctan2(num, den)).sum(axis=1) / (4.0 * math.pi)
    return out


def clear_of_mesh(points, vertices, triangles, gap: float) -> np.ndarray:
    """Mask (P,) of the points (P, 3) [m] outside the solid a mesh bounds and at least `gap` [m]
    from its surface. Points farther than `gap` from the mesh's bounding box are clear without
    the per-triangle tests."""
    pts = np.ascontiguousarray(np.asarray(points, dtype=np.float64).reshape(-1, 3))
    v = np.asarray(vertices, dtype=np.float64)
    t = np.asarray(triangles, dtype=np.int64)
    ok = np.ones(len(pts), dtype=bool)
    near = np.nonzero(np.all((pts > v.min(0) - gap) & (pts < v.max(0) + gap), axis=1))[0]
    if len(near):
        p = pts[near]
        bad = mesh_distance(p, v, t, chunk=_chunk(len(t))) < gap
        bad |= np.abs(mesh_winding_number(p, v, t)) > 0.5
        ok[near[bad]] = False
    return ok


def edge_defects(triangles) -> tuple[int, int]:
    """(open, misoriented): the edges not shared by exactly two triangles (holes, non-manifold
    edges) and those shared by two triangles that run along them in the same direction (the
    neighbours' orientations disagree). (0, 0) for a closed, consistently oriented surface."""
    t = np.asarray(triangles, dtype=np.int64)
    directed = np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]])
    undirected = np.sort(directed, axis=1)
    _, inverse, counts = np.unique(undirected, axis=0, return_inverse=True, return_counts=True)
    open_edges = int(np.count_nonzero(counts != 2))
    # a pair of consistently oriented triangles runs along their edge once each way
    forward = (directed[:, 0] < directed[:, 1]).astype(np.int64)
    ways = np.bincount(inverse.reshape(-1), weights=forward, minlength=len(counts))
    misoriented = int(np.count_nonzero((counts == 2) & (ways != 1)))
    return open_edges, misoriented


def stl_problems(stirrer, base_dir: str, container_radius: float, container_height: float, axis_height: float, d: float):
    """The problems (a list, empty: none) of the `stirrer.stl` mesh of a scenario's `stirrer`
    section, placed with its origin on the axis at `axis_height` [m] in a container of
    `container_radius` and `container_height` [m] filled with beads of diameter `d` [m]; one line
    each naming the key, the file and the sizes. The file is known to exist in `base_dir`."""
    st = stirrer
    key = f"stirrer.stl = {st.stl!r}"
    path = os.path.join(base_dir, st.stl)
    try:
        mesh = load_mesh(path, scale=st.stl_scale, name="stirrer")
    except ImportError as exc:
        return [f"{key}: a mesh stirrer needs trimesh ({exc})"]
    except Exception as exc:  # noqa: BLE001  (trimesh raises many kinds on a file it cannot read)
        return [f"{key}: {path} cannot be read as a mesh ({type(exc).__name__}: {str(exc)[:200]})"]
    if len(mesh.triangles) == 0:
        return [f"{key}: {path} has no triangles"]
    open_edges, misoriented = edge_defects(mesh.triangles)
    if open_edges:
        return [
            f"{key}: the mesh {path} is not watertight ({open_edges} edges not shared by exactly two triangles): its inside "
            "is not defined, so beads could be placed inside the stirrer or leak into it through the holes; close the mesh "
            "(trimesh's fill_holes, or the CAD tool's export as a closed solid)"
        ]
    if misoriented:
        return [
            f"{key}: the mesh {path} is not consistently oriented ({misoriented} edges between triangles facing opposite "
            "ways): its inside is not defined, so beads could be placed inside the stirrer; fix it (trimesh's fix_normals)"
        ]
    R, H = container_radius, container_height
    lo, hi = mesh.vertices.min(0), mesh.vertices.max(0)
    extent = float(np.max(hi - lo))
    size = max(2 * R, H)  # the container's larger dimension
    if extent > UNIT_FACTOR * size or extent < size / UNIT_FACTOR:
        hint = (
            "is the file in millimetres? then set stirrer.stl_scale: 0.001 (0.01 for centimetres)"
            if extent > UNIT_FACTOR * size
            else "check the file's unit (stirrer.stl_scale: 1 for metres, 0.001 for millimetres)"
        )
        return [
            f"stirrer.stl_scale = {st.stl_scale!r}: the mesh {path} is then {extent:.3g} m across, {extent / size:.3g} times "
            f"the container ({size:g} m; allowed {1 / UNIT_FACTOR:g} to {UNIT_FACTOR:g} times): {hint}"
        ]
    problems = []
    z = axis_height
    swept = float(np.max(np.hypot(mesh.vertices[:, 0], mesh.vertices[:, 1])))
    if swept > R - d:
        problems.append(
            f"{key}: the mesh turns within a radius of {swept:.4g} m about the container's axis; it must clear the side "
            f"wall (radius {R:g} m) by one bead diameter: at most {R - d:.4g} m"
        )
    where = f"(axis at z = {z:.4g} m: stirrer.depth {st.depth:g} m below container.height {H:g} m)"
    if z + lo[2] < 2 * d:
        problems.append(
            f"{key}: the mesh reaches down to z = {z + lo[2]:.4g} m {where}; it must stay 2 bead diameters above the floor: "
            f"z >= {2 * d:.4g} m"
        )
    if z + hi[2] > H - d:
        problems.append(
            f"{key}: the mesh reaches up to z = {z + hi[2]:.4g} m {where}; the bed must cover it by one bead diameter: "
            f"z <= {H - d:.4g} m"
        )
    return problems
