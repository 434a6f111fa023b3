"""3D figures of an analysed run, rendered off-screen with pyvista (`warpdem plot`).

- isosurfaces: semi-transparent surfaces of constant coarse-grained pressure P / (rho_g g L)
  around the stirrer (Guillard et al. 2015, Fig. 5), with the stirrer and the container.
- ellipsoids: stress ellipsoids on a subsample of the grid (Fig. 7): axes along the principal
  directions, semi-axes proportional to sigma_i / P, coloured by P / (rho_g g L).

Lengths are drawn in units of the stirrer length L [m]. Grid points flagged invalid by the
analysis (averaging sphere outside the container or touching the stirrer) are never used:
only grid cells whose eight corners are valid are contoured. pyvista is imported here only,
when a 3D figure is asked for.
"""

from __future__ import annotations

import json

import numpy as np

from warpdem.analysis.coarse import rotation_z
from warpdem.analysis.profiles import principal_fields
from warpdem.engine import STANDARD_GRAVITY
from warpdem.errors import ConfigError

DEFAULT_SIZE = (1200, 900)  # pixels


def require_pyvista(figure: str = "isosurfaces"):
    """The pyvista module, or a ConfigError saying how to install it."""
    try:
        import pyvista as pv  # noqa: PLC0415  optional dependency: the 3D figures only
    except (ImportError, OSError) as exc:  # OSError: VTK present but its shared libraries are not
        raise ConfigError(
            [
                f"--figure {figure} needs the pyvista package (3D rendering, {exc.__class__.__name__}: {exc}); "
                f'install it with `pip install -e ".[viz]"` (or `pip install pyvista`)'
            ]
        ) from None
    return pv


def _stirrer_vertices(h, g):
    """Stirrer vertices [m] and triangles in the frame of analysis group g: from the last
    snapshot of its window (rotated back by the mesh angle in the rotating frame), or None."""
    snaps = h.get("snapshots")
    if snaps is None:
        return None
    keys = [k for k in sorted(snaps.keys(), key=int) if "stirrer_vertices" in snaps[k]]
    if not keys:
        return None
    t0, t1 = float(g.attrs.get("turns_from", -np.inf)), float(g.attrs.get("turns_to", np.inf))
    inside = [k for k in keys if t0 <= float(snaps[k].attrs.get("turns", 0.0)) <= t1]
    s = snaps[(inside or keys)[-1]]
    v = np.asarray(s["stirrer_vertices"][()], dtype=np.float64)
    if g.attrs.get("frame", "rotating") == "rotating":
        v = v @ rotation_z(float(s.attrs.get("mesh_angle", 0.0)))  # x' = Q^T x, as warpdem.analysis.fields does
    return v, np.asarray(s["stirrer_triangles"][()], dtype=np.int64)


def _stirrer_mesh(pv, h, g, scn, L):
    st = _stirrer_vertices(h, g)
    if st is None:  # no mesh stored: the nominal cylinder along x, as plots.py draws its outline
        za = scn["derived"]["axis_height"]
        return pv.Cylinder(
            center=(0, 0, za / L), direction=(1, 0, 0), radius=0.5 * scn["stirrer"]["diameter"] / L, height=1.0, resolution=48
        )
    v, t = st
    faces = np.hstack([np.full((len(t), 1), 3), t]).ravel()
    return pv.PolyData(v / L, faces)


def _container_lines(pv, rc, top, n=96):
    """Floor and top circles and four vertical lines of the container (lengths in L)."""
    a = np.linspace(0.0, 2 * np.pi, n + 1)
    meshes = []
    for z in (0.0, top):
        meshes.append(pv.lines_from_points(np.column_stack([rc * np.cos(a), rc * np.sin(a), np.full_like(a, z)])))
    for b in np.arange(4) * 0.5 * np.pi + 0.25 * np.pi:
        meshes.append(pv.Line((rc * np.cos(b), rc * np.sin(b), 0.0), (rc * np.cos(b), rc * np.sin(b), top)))
    return meshes


def _grid(g):
    """Grid shape, axes (3 arrays [m]) and (nx, ny, nz, ...) views of the analysis group."""
    shape = tuple(int(n) for n in g.attrs["grid_shape"])
    pts = g["points"][()].reshape(shape + (3,))
    axes = (pts[:, 0, 0, 0], pts[0, :, 0, 1], pts[0, 0, :, 2])
    return shape, axes, pts


def _spacing(ax):
    return float(np.diff(ax).mean()) if len(ax) > 1 else 1.0


def _levels(values, n=4):
    """n pressure levels spread over the bulk (15th to 85th percentile) of the valid values."""
    lo, hi = np.percentile(values, [15, 85])
    if not hi > lo:
        lo, hi = float(values.min()), float(values.max())
    return [float(f"{v:.2g}") for v in np.linspace(lo, hi, n)] if hi > lo else [float(lo)]


def _plotter(pv, size, title):
    pl = pv.Plotter(off_screen=True, window_size=[int(size[0]), int(size[1])])
    pl.set_background("white")
    pl.add_text(title, font_size=10, color="black", position="upper_left")
    return pl


def _finish(pl, out):
    # oblique view from the -y side and above, z up, fitted to everything drawn
    pl.view_vector((0.9, -1.6, 0.6), viewup=(0, 0, 1))
    pl.camera.zoom(0.95)
    pl.add_axes(xlabel="x/L", ylabel="y/L", zlabel="z/L", color="black")
    pl.screenshot(out)
    pl.close()


def render(h, path: str, figure: str, gname: str, out: str, size=None, levels=None, max_glyphs: int = 400) -> str:
    """Draw `figure` (isosurfaces or ellipsoids) of analysis group `gname` of the open file h
    into the PNG `out` (size: (width, height) in pixels). levels: isosurface values of
    P / (rho_g g L) (default: four levels over the bulk of the field)."""
    pv = require_pyvista(figure)
    scn = json.loads(h.attrs["scenario"])
    L, rho = scn["stirrer"]["length"], scn["beads"]["density"]
    scale_p = rho * STANDARD_GRAVITY * L  # [Pa]
    size = tuple(size or DEFAULT_SIZE)
    g = h["analysis"][gname]
    shape, axes, pts = _grid(g)
    valid = g["valid"][()].reshape(shape).astype(bool)
    P = g["pressure"][()].reshape(shape) / scale_p
    if not valid.any():
        raise ConfigError(
            [
                f"analysis {gname!r} of {path!r} has no valid grid point: "
                "rerun `warpdem analyze` with a finer --grid or a smaller --radius"
            ]
        )
    rc = scn["derived"]["container_radius"] / L
    top = float(h.attrs.get("free_surface_height", axes[2][-1] + 0.5 * _spacing(axes[2]))) / L
    stirrer = _stirrer_mesh(pv, h, g, scn, L)
    label = "P / (rho_g g L)"
    bar = dict(
        title=label,
        color="black",
        vertical=True,
        position_x=0.86,
        position_y=0.2,
        height=0.6,
        width=0.06,
        title_font_size=14,
        label_font_size=12,
        fmt="%.2f",
    )
    frame = g.attrs.get("frame", "rotating")
    where = "frame of the stirrer" if frame == "rotating" else "lab frame, stirrer at the end of the window"
    if figure == "isosurfaces":
        img = pv.ImageData(dimensions=shape, spacing=tuple(_spacing(a) / L for a in axes), origin=tuple(a[0] / L for a in axes))
        # VTK orders points x fastest (Fortran order of [ix, iy, iz]); masked points become NaN
        # and are dropped with every cell they touch before contouring, so they never enter an
        # interpolation
        img.point_data["P"] = np.where(valid, P, np.nan).ravel(order="F")
        img.point_data["valid"] = valid.astype(np.float64).ravel(order="F")
        cells = img.threshold(0.5, scalars="valid", preference="point", all_scalars=True)
        if cells.n_cells == 0:
            raise ConfigError(
                [
                    f"analysis {gname!r} of {path!r}: no grid cell has eight valid corners to contour; "
                    f"rerun `warpdem analyze` with a finer --grid or a smaller --radius"
                ]
            )
        p_valid = P[valid]
        lv = sorted(levels) if levels is not None else _levels(p_valid)
        # colours span the levels (so each surface has its own), with a margin that keeps the end
        # labels off the bar's title
        pad = 0.1 * (lv[-1] - lv[0])
        clim = (lv[0] - pad, lv[-1] + pad) if pad > 0 else (float(p_valid.min()), float(p_valid.max()))
        surf = cells.contour(isosurfaces=lv, scalars="P")
        pl = _plotter(
            pv,
            size,
            f"{scn.get('name', '')}: {gname.replace('_', ' ')}: pressure isosurfaces\n"
            f"P/(rho_g g L) = {', '.join(f'{v:g}' for v in lv)}; lengths in L ({where})",
        )
        if surf.n_points:
            # no depth peeling: with Mesa's off-screen EGL it renders translucent meshes blank
            pl.add_mesh(
                surf,
                scalars="P",
                cmap="viridis",
                clim=clim,
                opacity=0.5,
                smooth_shading=True,
                scalar_bar_args=dict(bar, n_labels=0),
                annotations={v: f"{v:g}" for v in lv},
            )
        else:
            pl.add_text("no isosurface at these levels", position="lower_left", font_size=10, color="red")
    elif figure == "ellipsoids":
        lam, vec = principal_fields(g)
        lam, vec = lam.reshape(shape + (3,)), vec.reshape(shape + (3, 3))
        # about isotropic spacing of the subsample, coarsened until it has at most max_glyphs points
        cell = np.array([_spacing(a) for a in axes])
        base = np.array([max(1, round(cell.max() / c)) if n > 1 else 1 for c, n in zip(cell, shape)])
        k = 1
        while True:
            sl = tuple(slice((n % (s * k)) // 2, None, s * k) for n, s in zip(shape, base))
            keep = valid[sl] & (P[sl] > 0)
            if keep.sum() <= max_glyphs or np.all(base * k >= shape):
                break
            k += 1
        if not keep.any():
            raise ConfigError([f"analysis {gname!r} of {path!r}: no valid grid point with P > 0 to draw"])
        c, Pk = pts[sl][keep] / L, P[sl][keep]
        ratio = np.clip(lam[sl][keep] / (Pk[:, None] * scale_p), 0.0, None)  # sigma_i / P; tension drawn flat
        V = vec[sl][keep].copy()
        V[np.linalg.det(V) < 0, :, 2] *= -1  # right-handed axes keep the sphere's outward normals
        spacing = float((base * k * cell).min()) / L
        semi = 0.45 * spacing * ratio / ratio.max()  # the largest ellipsoid just fits its cell
        sphere = pv.Sphere(radius=1.0, theta_resolution=16, phi_resolution=10)
        u = np.asarray(sphere.points, dtype=np.float64)
        tri = sphere.faces.reshape(-1, 4)[:, 1:]
        m = len(u)
        # x = c + V diag(semi) u, for all glyphs at once
        xyz = c[:, None, :] + np.einsum("gij,gj,pj->gpi", V, semi, u)
        faces = np.hstack([np.full((len(c) * len(tri), 1), 3), (tri[None] + m * np.arange(len(c))[:, None, None]).reshape(-1, 3)])
        glyphs = pv.PolyData(xyz.reshape(-1, 3), faces.ravel())
        glyphs.point_data["P"] = np.repeat(Pk, m)
        glyphs = glyphs.compute_normals(auto_orient_normals=False, split_vertices=False)
        pl = _plotter(
            pv,
            size,
            f"{scn.get('name', '')}: {gname.replace('_', ' ')}: stress ellipsoids\n"
            f"semi-axes ~ sigma_i / P along the principal directions; lengths in L ({where})",
        )
        pl.add_mesh(
            glyphs, scalars="P", cmap="viridis", clim=(float(Pk.min()), float(Pk.max())), smooth_shading=True, scalar_bar_args=bar
        )
    else:
        raise ConfigError([f"--figure = {figure!r}: allowed 3D figures: isosurfaces, ellipsoids"])
    pl.add_mesh(stirrer, color="lightgray", smooth_shading=True, split_sharp_edges=True, specular=0.3)
    for line in _container_lines(pv, rc, top):
        pl.add_mesh(line, color="dimgray", line_width=2)
    _finish(pl, out)
    return out
