"""Triangle meshes: generators, file loading (trimesh, imported lazily) and the topology the
sphere-triangle contact needs (edges, flat-face groups, vertex-to-triangle lists).

Coordinates in metres. Generators return meshes with consistent (outward) winding.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from warpdem.errors import ConfigError


@dataclass
class TriMesh:
    """Vertices (V, 3) float64 [m] and triangles (T, 3) int32 vertex indices."""

    vertices: np.ndarray
    triangles: np.ndarray
    name: str = "mesh"
    _topology: dict | None = field(default=None, repr=False, compare=False)

    def __post_init__(self):
        self.vertices = np.ascontiguousarray(self.vertices, dtype=np.float64).reshape(-1, 3)
        self.triangles = np.ascontiguousarray(self.triangles, dtype=np.int32).reshape(-1, 3)
        problems = []
        if len(self.triangles) == 0:
            problems.append(f"mesh '{self.name}': has no triangles")
        elif self.triangles.min() < 0 or self.triangles.max() >= len(self.vertices):
            problems.append(f"mesh '{self.name}': triangle indices must lie in [0, {len(self.vertices) - 1}]")
        if not np.all(np.isfinite(self.vertices)):
            problems.append(f"mesh '{self.name}': vertices must be finite")
        if problems:
            raise ConfigError(problems)
        area = np.linalg.norm(self._cross(), axis=1)
        if np.any(area <= 1e-14 * max(1.0, np.ptp(self.vertices) ** 2)):
            raise ConfigError([f"mesh '{self.name}': {int(np.sum(area <= 0))} degenerate (zero-area) triangles"])

    def _cross(self):
        v = self.vertices[self.triangles]
        return np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])

    @property
    def normals(self) -> np.ndarray:
        c = self._cross()
        return c / np.linalg.norm(c, axis=1, keepdims=True)

    def transformed(self, rotation=None, translation=(0.0, 0.0, 0.0)) -> "TriMesh":
        """A copy rotated by the 3x3 matrix `rotation` about the origin, then translated [m]."""
        x = self.vertices if rotation is None else self.vertices @ np.asarray(rotation, dtype=np.float64).T
        return TriMesh(x + np.asarray(translation, dtype=np.float64), self.triangles.copy(), self.name)

    def topology(self, coplanar_tol: float = 1e-9) -> dict:
        """Edges, flat-face groups and vertex-to-triangle lists (cached).

        Two triangles sharing an edge are in the same flat group when their normals agree to
        `coplanar_tol` (1 - |n1.n2|). An edge is *interior* to a group when both its triangles
        are in it; a vertex is interior when all its triangles are in one group."""
        if self._topology is not None:
            return self._topology
        tris = self.triangles
        T = len(tris)
        local = np.stack([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]], axis=1).reshape(-1, 2)
        key = np.sort(local, axis=1)
        uniq, inverse = np.unique(key, axis=0, return_inverse=True)
        inverse = inverse.reshape(-1)
        tri_edges = inverse.reshape(T, 3).astype(np.int32)
        E = len(uniq)
        edge_tris = np.full((E, 2), -1, dtype=np.int32)
        owner_tri = np.repeat(np.arange(T, dtype=np.int32), 3)
        order = np.argsort(inverse, kind="stable")
        counts = np.bincount(inverse, minlength=E)
        starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
        first = owner_tri[order[starts]]
        edge_tris[:, 0] = first
        has2 = counts >= 2
        edge_tris[has2, 1] = owner_tri[order[starts[has2] + 1]]
        manifold = counts <= 2
        # flat groups by union-find over coplanar, manifold edges
        nrm = self.normals
        parent = np.arange(T)

        def find(a):
            while parent[a] != a:
                parent[a] = parent[parent[a]]
                a = parent[a]
            return a

        for e in np.nonzero(has2 & manifold)[0]:
            t0, t1 = edge_tris[e]
            if 1.0 - abs(float(nrm[t0] @ nrm[t1])) < coplanar_tol:
                r0, r1 = find(t0), find(t1)
                if r0 != r1:
                    parent[max(r0, r1)] = min(r0, r1)
        roots = np.array([find(t) for t in range(T)])
        _, tri_group = np.unique(roots, return_inverse=True)
        tri_group = tri_group.astype(np.int32)
        edge_group = np.full(E, -1, dtype=np.int32)
        same = has2 & manifold & (tri_group[edge_tris[:, 0]] == tri_group[np.maximum(edge_tris[:, 1], 0)])
        edge_group[same] = tri_group[edge_tris[same, 0]]
        # vertex -> triangles (CSR)
        V = len(self.vertices)
        flat_v = tris.reshape(-1)
        order_v = np.argsort(flat_v, kind="stable")
        vertex_tris = (order_v // 3).astype(np.int32)
        vcount = np.bincount(flat_v, minlength=V)
        vertex_tri_start = np.concatenate([[0], np.cumsum(vcount)]).astype(np.int32)
        vertex_group = np.full(V, -1, dtype=np.int32)
        for vtx in range(V):
            ts = vertex_tris[vertex_tri_start[vtx] : vertex_tri_start[vtx + 1]]
            if len(ts) and np.all(tri_group[ts] == tri_group[ts[0]]):
                vertex_group[vtx] = tri_group[ts[0]]
        # a vertex on a non-manifold edge is a corner even if its triangles share a group
        nonmanifold_v = np.unique(uniq[~manifold].reshape(-1))
        vertex_group[nonmanifold_v] = -1
        self._topology = {
            "tri_edges": tri_edges,
            "edge_vertices": uniq.astype(np.int32),
            "edge_tris": edge_tris,
            "tri_group": tri_group,
            "n_groups": int(tri_group.max()) + 1,
            "edge_group": edge_group,
            "vertex_group": vertex_group,
            "vertex_tri_start": vertex_tri_start,
            "vertex_tris": vertex_tris,
        }
        return self._topology


def segment_distance(points, a, b) -> np.ndarray:
    """Distance [m] of points (N, 3) to the segment a-b (e.g. the axis of a capped cylinder)."""
    ab = np.asarray(b, dtype=np.float64) - a
    t = np.clip(((points - a) @ ab) / (ab @ ab), 0.0, 1.0)
    return np.linalg.norm(points - (a + t[:, None] * ab), axis=1)


def _frame(axis):
    a = np.asarray(axis, dtype=np.float64)
    a = a / np.linalg.norm(a)
    helper = np.array([0.0, 0.0, 1.0]) if abs(a[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    u = np.cross(helper, a)
    u /= np.linalg.norm(u)
    v = np.cross(a, u)
    return a, u, v


def capped_cylinder(
    radius: float,
    length: float,
    n_around: int = 32,
    n_along: int = 12,
    center=(0.0, 0.0, 0.0),
    axis=(1.0, 0.0, 0.0),
    name="cylinder",
) -> TriMesh:
    """Closed cylinder of `radius` and `length` [m] about `axis` through `center`: n_around
    facets on the perimeter, n_along segments along, fan-triangulated caps.
    Triangles: 2 n_around n_along + 2 n_around (832 for the paper's 32 x 12)."""
    if n_around < 3 or n_along < 1:
        raise ConfigError([f"capped_cylinder: n_around = {n_around} must be >= 3 and n_along = {n_along} >= 1"])
    a, u, v = _frame(axis)
    c = np.asarray(center, dtype=np.float64)
    phi = 2 * np.pi * np.arange(n_around) / n_around
    ring = radius * (np.cos(phi)[:, None] * u + np.sin(phi)[:, None] * v)
    s = np.linspace(-0.5 * length, 0.5 * length, n_along + 1)
    verts = (c + s[:, None, None] * a + ring[None]).reshape(-1, 3)
    tris = []
    for k in range(n_along):
        for q in range(n_around):
            p0 = k * n_around + q
            p1 = k * n_around + (q + 1) % n_around
            p2 = p0 + n_around
            p3 = p1 + n_around
            tris += [(p0, p1, p3), (p0, p3, p2)]
    c0 = len(verts)
    c1 = c0 + 1
    verts = np.vstack([verts, c - 0.5 * length * a, c + 0.5 * length * a])
    top = n_along * n_around
    for q in range(n_around):
        tris.append((c0, (q + 1) % n_around, q))
        tris.append((c1, top + q, top + (q + 1) % n_around))
    return TriMesh(verts, np.array(tris), name)


def cylinder_container(
    radius: float,
    height: float,
    n_around: int = 64,
    n_along: int = 1,
    bottom: bool = True,
    top: bool = False,
    base_center=(0.0, 0.0, 0.0),
    name="container",
) -> TriMesh:
    """Vertical cylindrical container [m]: side wall from z = base to base + height, with an
    optional flat bottom and top (fan-triangulated). Normals point into the container."""
    m = capped_cylinder(
        radius, height, n_around, n_along, center=np.asarray(base_center) + [0, 0, 0.5 * height], axis=(0, 0, 1), name=name
    )
    n_side = 2 * n_around * n_along
    tris = m.triangles
    keep = list(range(n_side))
    caps = tris[n_side:]
    bottom_caps = caps[0::2]
    top_caps = caps[1::2]
    out = [tris[keep]]
    if bottom:
        out.append(bottom_caps)
    if top:
        out.append(top_caps)
    t = np.vstack(out)[:, ::-1]  # flip winding: inward normals
    used = np.unique(t)
    remap = -np.ones(len(m.vertices), dtype=np.int64)
    remap[used] = np.arange(len(used))
    return TriMesh(m.vertices[used], remap[t], name)


def rectangle(center, half_u, half_v, nu: int = 1, nv: int = 1, name="rectangle", alternate_diagonals: bool = True) -> TriMesh:
    """Flat rectangle center +- half_u +- half_v [m], split into nu x nv quads of two triangles
    (diagonals alternate so that no line of edges runs straight across)."""
    c = np.asarray(center, dtype=np.float64)
    hu = np.asarray(half_u, dtype=np.float64)
    hv = np.asarray(half_v, dtype=np.float64)
    s = np.linspace(-1, 1, nu + 1)
    t = np.linspace(-1, 1, nv + 1)
    verts = (c + s[:, None, None] * hu + t[None, :, None] * hv).reshape(-1, 3)
    tris = []
    for a in range(nu):
        for b in range(nv):
            p0 = a * (nv + 1) + b
            p1 = (a + 1) * (nv + 1) + b
            p2 = p1 + 1
            p3 = p0 + 1
            if alternate_diagonals and (a + b) % 2:
                tris += [(p0, p1, p3), (p1, p2, p3)]
            else:
                tris += [(p0, p1, p2), (p0, p2, p3)]
    return TriMesh(verts, np.array(tris), name)


def disc(radius: float, n_around: int = 32, center=(0.0, 0.0, 0.0), normal=(0.0, 0.0, 1.0), name="disc") -> TriMesh:
    """Flat disc of `radius` [m], a fan of n_around triangles around its centre."""
    a, u, v = _frame(normal)
    c = np.asarray(center, dtype=np.float64)
    phi = 2 * np.pi * np.arange(n_around) / n_around
    ring = c + radius * (np.cos(phi)[:, None] * u + np.sin(phi)[:, None] * v)
    verts = np.vstack([c, ring])
    tris = [(0, 1 + q, 1 + (q + 1) % n_around) for q in range(n_around)]
    return TriMesh(verts, np.array(tris), name)


def load_mesh(path, scale: float = 1.0, name: str | None = None) -> TriMesh:
    """Read an STL/OBJ/PLY file through trimesh (imported here, not at package import).
    `scale` converts the file's units to metres (0.001 for a file in millimetres)."""
    try:
        import trimesh  # noqa: PLC0415
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError("load_mesh needs trimesh: pip install trimesh") from exc
    m = trimesh.load(path, force="mesh", process=True)
    return TriMesh(np.asarray(m.vertices) * scale, np.asarray(m.faces), name or str(path))


def _segment_distance(p, a, b):
    """|p - closest point of segment ab|; p (P, 1, 3), a, b (1, T, 3)."""
    ab = b - a
    t = np.einsum("ptk,ptk->pt", p - a, np.broadcast_to(ab, (p.shape[0],) + ab.shape[1:]))
    den = np.einsum("tk,tk->t", ab[0], ab[0])
    t = np.clip(t / np.where(den > 0, den, 1.0), 0.0, 1.0)
    return np.linalg.norm(p - (a + t[..., None] * ab), axis=-1)


def mesh_distance(points, vertices, triangles, chunk=256) -> np.ndarray:
    """Unsigned distance (P,) from each point (P, 3) [m] to a triangle mesh's surface [m]
    (`points` may also be an object with a `points` attribute, such as an analysis grid)."""
    pts = np.ascontiguousarray(np.asarray(getattr(points, "points", points), dtype=np.float64).reshape(-1, 3))
    v = np.asarray(vertices, dtype=np.float64)
    t = np.asarray(triangles, dtype=np.int64)
    a, b, c = v[t[:, 0]][None], v[t[:, 1]][None], v[t[:, 2]][None]
    n = np.cross(b - a, c - a)
    nn = np.linalg.norm(n, axis=-1)
    unit = n / np.where(nn > 0, nn, 1.0)[..., None]
    out = np.empty(len(pts))
    for s in range(0, len(pts), chunk):
        p = pts[s : s + chunk, None, :]
        h = np.einsum("ptk,ptk->pt", p - a, np.broadcast_to(unit, (p.shape[0],) + unit.shape[1:]))
        q = p - h[..., None] * unit  # projection on the plane
        # inside test of the projection: same side of the three edges as the normal
        inside = np.broadcast_to(nn > 0, h.shape).copy()
        for e0, e1 in ((a, b), (b, c), (c, a)):
            inside &= np.einsum("ptk,ptk->pt", np.cross(e1 - e0, q - e0), np.broadcast_to(n, q.shape)) >= 0
        d = np.minimum(np.minimum(_segment_distance(p, a, b), _segment_distance(p, b, c)), _segment_distance(p, c, a))
        d = np.where(inside, np.abs(h), d)
        out[s : s + chunk] = d.min(axis=1)
    return out
