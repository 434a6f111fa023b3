"""Triangle meshes as geometry (docs/physics.md section 1): the generators' triangle counts,
topology (edges, flat groups, sharp edges and corners), enclosed volumes against closed forms
and normals; the STL round trip. No simulation: the contacts with these meshes are
`test_mesh_contacts.py`.

Units SI.
"""

import math

import numpy as np
import pytest

import warpdem as wd


def _signed_volume(mesh):
    # divergence theorem: V = sum over triangles of v0 . (v1 x v2) / 6 (outward winding: V > 0)
    v = mesh.vertices[mesh.triangles]
    return float(np.sum(np.einsum("ij,ij->i", v[:, 0], np.cross(v[:, 1], v[:, 2]))) / 6.0)


def _prism_volume(r, length, n):
    # volume of the regular n-gon prism inscribed in the cylinder: (n/2) r^2 sin(2 pi / n) L
    return 0.5 * n * r * r * math.sin(2.0 * math.pi / n) * length


# ------------------------------------------------------------------------------------------
# Mesh generators and topology
# ------------------------------------------------------------------------------------------


def test_capped_cylinder_topology_and_volume():
    r, length, n_around, n_along = 2.5e-3, 30e-3, 32, 12  # the paper's stirrer mesh
    m = wd.capped_cylinder(r, length, n_around, n_along)
    topo = m.topology()
    # 2 n_around n_along side triangles + 2 n_around cap triangles = 832 (docs/physics.md section 1)
    assert len(m.triangles) == 2 * n_around * n_along + 2 * n_around == 832
    # closed 2-manifold: every edge has exactly two triangles, E = 3 T / 2
    assert len(topo["edge_tris"]) == 3 * 832 // 2
    assert np.all(topo["edge_tris"] >= 0)
    counts = np.bincount(topo["tri_edges"].reshape(-1), minlength=len(topo["edge_tris"]))
    assert np.all(counts == 2)
    # flat groups: 32 side facets of 2 n_along triangles each, and one fan group per cap
    sizes = np.bincount(topo["tri_group"])
    assert topo["n_groups"] == n_around + 2
    assert sorted(sizes.tolist()) == [2 * n_along] * n_around + [n_around] * 2
    nrm = m.normals
    for g in range(topo["n_groups"]):
        ng = nrm[topo["tri_group"] == g]
        assert np.max(np.abs(ng - ng[0])) < 1e-12  # a group is flat
    # sharp edges: the 32 x 12 seams between facets and the 2 x 32 rim edges; all other
    # edges lie inside a flat group (so a bead crossing them keeps its contact)
    assert int(np.sum(topo["edge_group"] < 0)) == n_around * n_along + 2 * n_around
    # corners: the ring vertices; the two cap centres are interior to their cap group
    assert int(np.sum(topo["vertex_group"] < 0)) == n_around * (n_along + 1)
    # enclosed volume = prism volume to 1e-12 relative (outward winding gives a positive sign)
    assert _signed_volume(m) == pytest.approx(_prism_volume(r, length, n_around), rel=1e-12)
    # outward normals on the side: n . (centroid - axis) > 0 (axis along x by default)
    c = m.vertices[m.triangles].mean(axis=1)
    side = np.abs(nrm[:, 0]) < 1e-12
    radial = c[side] * np.array([0.0, 1.0, 1.0])
    assert np.all(np.einsum("ij,ij->i", nrm[side], radial / np.linalg.norm(radial, axis=1, keepdims=True)) > 0.99)


def test_cylinder_container_inward_normals_open_top():
    r, h, n_around, n_along = 10e-3, 20e-3, 64, 4
    m = wd.cylinder_container(r, h, n_around, n_along)  # bottom=True, top=False
    topo = m.topology()
    assert len(m.triangles) == 2 * n_around * n_along + n_around
    nrm = m.normals
    c = m.vertices[m.triangles].mean(axis=1)
    side = np.abs(nrm[:, 2]) < 1e-12
    assert int(side.sum()) == 2 * n_around * n_along
    # side normals point to the axis: n = -radial unit vector at the facet centre (to
    # cos(pi/n) for a triangle centroid off the facet's mid-line)
    radial = c[side] * np.array([1.0, 1.0, 0.0])
    radial /= np.linalg.norm(radial, axis=1, keepdims=True)
    assert np.all(np.einsum("ij,ij->i", nrm[side], radial) < -0.99)
    # a bottom: n_around fan triangles at z = 0 with normal +z (into the container)
    bottom = ~side
    assert int(bottom.sum()) == n_around
    assert np.allclose(nrm[bottom], [0.0, 0.0, 1.0], atol=1e-12)
    assert np.allclose(m.vertices[m.triangles[bottom]][..., 2], 0.0, atol=1e-15)
    # open top: exactly the n_around rim edges at z = h have one triangle
    open_edges = topo["edge_tris"][:, 1] < 0
    assert int(open_edges.sum()) == n_around
    rim = m.vertices[topo["edge_vertices"][open_edges]]
    assert np.allclose(rim[..., 2], h, atol=1e-15)
    # inward winding: the enclosed volume comes out negative. The surface is open at the top;
    # taken about a point of the plane z = h, the missing lid would contribute v0.(v1 x v2) = 0
    # (its triangles are coplanar with that point), so the sum is -(prism volume) exactly.
    shifted = wd.TriMesh(m.vertices - [0.0, 0.0, h], m.triangles)
    assert _signed_volume(shifted) == pytest.approx(-_prism_volume(r, h, n_around), rel=1e-12)


# ------------------------------------------------------------------------------------------
# File round trip
# ------------------------------------------------------------------------------------------


def test_load_mesh_stl_round_trip(tmp_path):
    trimesh = pytest.importorskip("trimesh")
    m = wd.capped_cylinder(2.5e-3, 30e-3, 32, 12)  # the paper's stirrer mesh
    path = tmp_path / "stirrer.stl"
    trimesh.Trimesh(m.vertices, m.triangles, process=False).export(path)
    back = wd.load_mesh(path)
    assert len(back.triangles) == len(m.triangles) == 832
    assert len(back.vertices) == len(m.vertices)  # STL's per-facet vertices merged again
    # binary STL stores float32 vertices: the volume agrees to ~1e-7 relative
    assert _signed_volume(back) == pytest.approx(_signed_volume(m), rel=1e-6)
    assert back.topology()["n_groups"] == 34
    assert np.all(back.topology()["edge_tris"] >= 0)  # still closed
    # scale: a file in millimetres read with scale = 1e-3 gives the same volume in m^3
    trimesh.Trimesh(m.vertices * 1e3, m.triangles, process=False).export(tmp_path / "mm.stl")
    assert _signed_volume(wd.load_mesh(tmp_path / "mm.stl", scale=1e-3)) == pytest.approx(_signed_volume(m), rel=1e-6)
