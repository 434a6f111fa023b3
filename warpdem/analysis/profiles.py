"""Fields of an analysed run read back for the figures: the central axis profile (Figs. 5c,
6a), vertical cuts through the grid (Figs. 5, 7), the in-plane stress ellipses of a cut
(Fig. 7) and the principal stresses.

    axis_profile(path, STATIONARY), vertical_cut(path, STATIONARY), stress_ellipses(cut)
"""

from __future__ import annotations

import numpy as np

from warpdem.analysis.coarse import principal_stresses
from warpdem.analysis.fields import first_above_stirrer
from warpdem.analysis.runfile import FIRST, STATIONARY, analysis_groups, attr, geometry, has_analysis, open_run
from warpdem.errors import ConfigError
from warpdem.io.reduce import DERIVED_FIELDS

__all__ = [
    "FIRST",
    "STATIONARY",
    "analysis_groups",
    "has_analysis",
    "axis_profile",
    "vertical_cut",
    "stress_ellipses",
    "principal_fields",
]


def axis_profile(path: str, group: str = STATIONARY) -> dict:
    """Pressure and volume fraction on the central vertical axis from analysis/<group>:
    z [m], z_over_L, depth_over_L (below the free surface), pressure [Pa],
    pressure_dimensionless = P / (rho_g g L), volume_fraction, valid, axis_over_L (stirrer
    axis height / L), h_over_L (measured depth), surface_over_L, z_above_stirrer_over_L and
    pressure_above_stirrer_dimensionless (the first valid point above the stirrer, where
    analysis.py reads `pressure_above_stirrer`; NaN if none), and the group's attributes."""
    with open_run(path) as h:
        scn, L, D, scale = geometry(h)
        if "analysis" not in h or group not in h["analysis"]:
            raise ConfigError([f"{path!r}: no analysis/{group}; run `warpdem analyze {path}` (have {analysis_groups(path)})"])
        g = h["analysis"][group]
        a = g["axis_profile"]
        z = a["z"][:]
        zs = float(attr(h, "free_surface_height", scn["container"]["height"]))
        out = {
            "name": scn["name"],
            "E": scn["beads"]["E"],
            "E_star": scn["derived"]["E_star"],
            "z": z,
            "z_over_L": z / L,
            "depth_over_L": (zs - z) / L,
            "pressure": a["pressure"][:],
            "pressure_dimensionless": a["pressure"][:] / scale,
            "volume_fraction": a["volume_fraction"][:],
            "valid": a["valid"][:].astype(bool),
            "axis_over_L": scn["derived"]["axis_height"] / L,
            "h_over_L": attr(h, "depth_over_L"),
            "surface_over_L": zs / L,
            "L": L,
            "D": D,
            "scale": scale,
        }
        k = first_above_stirrer(z, out["valid"], scn["derived"]["axis_height"], D)
        out["z_above_stirrer_over_L"] = float(z[k] / L) if k >= 0 else float("nan")
        out["pressure_above_stirrer_dimensionless"] = float(out["pressure_dimensionless"][k]) if k >= 0 else float("nan")
        out["attrs"] = {k: attr(g, k) for k in g.attrs}
        return out


def vertical_cut(path: str, group: str = STATIONARY, normal: str = "y", offset: float = 0.0) -> dict:
    """Fields of analysis/<group> on the vertical plane `normal` = offset [m] (rotating frame:
    "y" is the plane through the stirrer axis, "x" one across it), interpolated linearly between
    the two nearest grid planes (a point is valid where both are). Returns u [m] (x for normal
    "y", y for "x") and z [m] as 2D arrays [i_u, i_z], u_over_L, z_over_L, pressure [Pa],
    pressure_dimensionless = P / (rho_g g L), volume_fraction, stress (.., 3, 3) [Pa],
    stress_plane (.., 2, 2) [Pa] (the in-plane block: (u, z)), valid, axis_over_L, L, D, cell (du, dz) [m]."""
    if normal not in ("x", "y"):
        raise ConfigError([f"normal = {normal!r}: allowed: x, y"])
    with open_run(path) as h:
        scn, L, D, scale = geometry(h)
        if "analysis" not in h or group not in h["analysis"]:
            raise ConfigError([f"{path!r}: no analysis/{group}; run `warpdem analyze {path}` (have {analysis_groups(path)})"])
        g = h["analysis"][group]
        shape = tuple(int(n) for n in g.attrs["grid_shape"])
        pts = g["points"][:].reshape(shape + (3,))
        fields = {
            "pressure": g["pressure"][:].reshape(shape),
            "volume_fraction": g["volume_fraction"][:].reshape(shape),
            "stress": g["stress"][:].reshape(shape + (3, 3)),
            "valid": g["valid"][:].reshape(shape).astype(bool),
        }
    ax = 1 if normal == "y" else 0
    coord = pts[0, :, 0, 1] if ax == 1 else pts[:, 0, 0, 0]
    j1 = int(np.clip(np.searchsorted(coord, offset), 1, len(coord) - 1)) if len(coord) > 1 else 0
    j0 = max(j1 - 1, 0)
    w = 0.0 if j0 == j1 else float(np.clip((offset - coord[j0]) / (coord[j1] - coord[j0]), 0.0, 1.0))

    def take(a, j):
        return a[:, j] if ax == 1 else a[j]

    out = {k: (1 - w) * take(v, j0) + w * take(v, j1) for k, v in fields.items() if k != "valid"}
    out["valid"] = (
        take(fields["valid"], j0) & take(fields["valid"], j1) if 0.0 < w < 1.0 else take(fields["valid"], j0 if w == 0.0 else j1)
    )
    p = take(pts, j0)
    iu = 0 if normal == "y" else 1
    u, z = p[..., iu], p[..., 2]
    out.update(
        u=u,
        z=z,
        u_over_L=u / L,
        z_over_L=z / L,
        pressure_dimensionless=out["pressure"] / scale,
        stress_plane=out["stress"][..., [iu, 2], :][..., :, [iu, 2]],
        normal=normal,
        offset=offset,
        L=L,
        D=D,
        scale=scale,
        axis_over_L=scn["derived"]["axis_height"] / L,
        name=scn["name"],
        cell=(float(np.diff(u[:, 0]).mean()) if u.shape[0] > 1 else L, float(np.diff(z[0]).mean()) if z.shape[1] > 1 else L),
    )
    return out


def stress_ellipses(cut: dict, z_stride: int = 1, valid_only: bool = True) -> dict:
    """The in-plane section of the stress ellipsoid OM = sigma.n / P (paper eq. 5) at every
    point of a `vertical_cut` with P > 0 (valid ones only unless valid_only is False; every
    `z_stride`-th grid row in z, to space them as in the other direction): centres u_over_L,
    z_over_L; valid; anisotropy (major - minor) / (major + minor); semi-axes major,
    minor (eigenvalues of the in-plane stress over P, dimensionless, major >= minor); angle [deg]
    of the major axis from the u axis; tilt [deg] of the major axis from the vertical (0 to 90);
    pressure_dimensionless (for the colour)."""
    S = cut["stress_plane"]
    P = cut["pressure"]
    ok = (cut["valid"] if valid_only else np.ones_like(cut["valid"])) & (P > 0)
    ok[:, np.arange(ok.shape[1]) % max(1, int(z_stride)) != 0] = False
    lam, vec = np.linalg.eigh(S[ok])  # ascending: column 1 is the major direction
    major = vec[:, :, 1]
    angle = np.degrees(np.arctan2(major[:, 1], major[:, 0]))
    tilt = np.degrees(np.arccos(np.clip(np.abs(major[:, 1]), 0.0, 1.0)))
    a, b = np.abs(lam[:, 1]) / P[ok], np.abs(lam[:, 0]) / P[ok]
    return {
        "u_over_L": cut["u_over_L"][ok],
        "z_over_L": cut["z_over_L"][ok],
        "valid": cut["valid"][ok],
        "major": a,
        "minor": b,
        "anisotropy": (a - b) / (a + b),
        "angle": angle,
        "tilt": tilt,
        "pressure_dimensionless": cut["pressure_dimensionless"][ok],
    }


def principal_fields(group) -> tuple[np.ndarray, np.ndarray]:
    """(principal stresses [Pa] descending, (n, 3); directions, (n, 3, 3), as columns) of an open
    analysis group: stored by `warpdem analyze`, recomputed from `stress` where `reduce` left
    them out."""
    if all(k in group for k in DERIVED_FIELDS):
        return group["principal_stresses"][()], group["principal_directions"][()]
    return principal_stresses(group["stress"][()].astype(np.float64))
