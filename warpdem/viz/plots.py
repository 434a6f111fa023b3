"""Figures from an analysed run (off-screen; imported only by `warpdem plot`).

    warpdem plot run.h5 --figure drag|profiles|pressure-map|ellipses|isosurfaces|ellipsoids
                        [--analysis stationary_rotating] [-o out.png] [--size 1200x900]

- drag: dimensionless drag F / (rho_g g L^2 D) against turns (paper Fig. 2).
- profiles: pressure and volume fraction along the central vertical axis, first half turn
  and stationary state when both were analysed (Figs. 5c, 6a).
- pressure-map: coarse-grained pressure in the vertical plane through the stirrer axis, in
  units of rho_g g L, with the stirrer outline (a 2D cut of Fig. 5).
- ellipses: the principal stresses in that plane drawn as ellipses with axes sigma.n / P
  along the in-plane principal directions, coloured by P (a 2D cut of Fig. 7).
- isosurfaces, ellipsoids: the same fields in 3D (Figs. 5 and 7), rendered with pyvista by
  warpdem.viz.render3d (pyvista is imported only for these two; `pip install -e ".[viz]"`).
The 2D figures are matplotlib PNGs, 720 x 540 pixels unless --size says otherwise.
"""

from __future__ import annotations

import json
import os
import re

import numpy as np

from warpdem.analysis.profiles import vertical_cut
from warpdem.analysis.runfile import ROTATE_ROW_STAGE
from warpdem.engine import STANDARD_GRAVITY
from warpdem.errors import ConfigError
from warpdem.io.output import open_output
from warpdem.viz.render3d import render, require_pyvista

FIGURES_2D = ("drag", "profiles", "pressure-map", "ellipses")
FIGURES_3D = ("isosurfaces", "ellipsoids")  # warpdem.viz.render3d (pyvista)
FIGURES = FIGURES_2D + FIGURES_3D
DPI = 120


def parse_size(text) -> tuple[int, int] | None:
    """'WxH' (or a (W, H) pair) in pixels -> (W, H); None stays None (each figure's default)."""
    if text is None:
        return None
    if isinstance(text, str):
        m = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", text)
        wh = (int(m.group(1)), int(m.group(2))) if m else None
    else:
        wh = tuple(int(v) for v in text) if len(text) == 2 else None
    if wh is None or not (64 <= wh[0] <= 8192 and 64 <= wh[1] <= 8192):
        raise ConfigError([f"--size = {text!r}: WIDTHxHEIGHT in pixels, each 64 to 8192, e.g. 1200x900"])
    return wh


def _analysis_group(h, path: str, analysis: str | None) -> str:
    """Name of the analysis group to draw (default: the first), or a ConfigError."""
    groups = sorted(h["analysis"].keys()) if "analysis" in h else []
    if not groups:
        raise ConfigError([f"{path!r} has no analysis: run `warpdem analyze {path}` first"])
    gname = analysis or groups[0]
    if gname not in groups:
        raise ConfigError([f"--analysis = {gname!r}: not in the file (have {groups})"])
    return gname


def _plt():
    import matplotlib  # noqa: PLC0415  optional dependency, and the backend is chosen before pyplot loads

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415  after matplotlib.use

    return plt


def plot(path: str, figure: str, analysis: str | None = None, output: str | None = None, size=None) -> str:
    """Write `figure` of the run file `path` as a PNG (default <path>_<figure>.png) and return
    its path; size: (width, height) or 'WxH' in pixels."""
    if figure not in FIGURES:
        raise ConfigError([f"--figure = {figure!r}: allowed: {', '.join(FIGURES)}"])
    size = parse_size(size)
    if figure in FIGURES_3D:
        require_pyvista(figure)  # before reading the file: the install is the first thing to fix
    with open_output(path) as h:
        scn = json.loads(h.attrs["scenario"])
        L, D, rho = scn["stirrer"]["length"], scn["stirrer"]["diameter"], scn["beads"]["density"]
        scale_p = rho * STANDARD_GRAVITY * L
        out = output or f"{os.path.splitext(path)[0]}_{figure}.png"
        if figure in FIGURES_3D:
            return render(h, path, figure, _analysis_group(h, path, analysis), out, size=size)
        plt = _plt()
        w, hgt = size or (720, 540)
        fig, ax = plt.subplots(figsize=(w / DPI, hgt / DPI), dpi=DPI)
        if figure == "drag":
            ts = h["timeseries"]
            rot = ts["stage"][:] == ROTATE_ROW_STAGE
            if not rot.any():
                raise ConfigError([f"{path!r}: the rotation stage has no time-series rows yet"])
            ax.plot(ts["turns"][:][rot], ts["drag_force"][:][rot] / (rho * STANDARD_GRAVITY * L**2 * D), lw=0.8)
            ax.set_xlabel("number of rotations")
            ax.set_ylabel(r"$F_{drag} / (\rho_g g L^2 D)$")
            ax.set_title(f"{scn['name']}: h/L = {h.attrs.get('depth_over_L', float('nan')):.2f}")
        else:
            groups = sorted(h["analysis"].keys()) if "analysis" in h else []
            gname = _analysis_group(h, path, analysis)
            if figure == "profiles":
                fig.clf()
                a1, a2 = fig.subplots(1, 2, sharey=True)
                for gname in groups:
                    a = h["analysis"][gname]["axis_profile"]
                    z, v = a["z"][:], a["valid"][:]
                    a1.plot(a["pressure"][:][v] / scale_p, z[v] / L, label=gname.replace("_", " "))
                    a2.plot(a["volume_fraction"][:][v], z[v] / L)
                za = scn["derived"]["axis_height"] / L
                for axx in (a1, a2):
                    axx.axhline(za, color="k", ls=":", lw=0.8)
                a1.set_xlabel(r"$P / (\rho_g g L)$")
                a2.set_xlabel(r"$\phi$")
                a1.set_ylabel("z / L")
                a1.legend(fontsize=7)
            else:
                # the vertical plane y = 0 through the stirrer axis (rotating frame), interpolated
                cut = vertical_cut(path, gname, normal="y", offset=0.0)
                x, z, valid = cut["u"], cut["z"], cut["valid"]
                P = cut["pressure"]
                Pm = np.where(valid, cut["pressure_dimensionless"], np.nan)
                za = scn["derived"]["axis_height"]
                if figure == "pressure-map":
                    cs = ax.contourf(x / L, z / L, Pm, levels=12, cmap="viridis")
                    fig.colorbar(cs, ax=ax, label=r"$P / (\rho_g g L)$")
                else:
                    from matplotlib.patches import Ellipse  # noqa: PLC0415  optional dependency

                    S = cut["stress_plane"]
                    cmap = plt.get_cmap("viridis")
                    finite = Pm[np.isfinite(Pm)]
                    lo, hi = (finite.min(), finite.max()) if finite.size else (0.0, 1.0)
                    cell = min(cut["cell"])
                    for a in range(x.shape[0]):
                        for b in range(x.shape[1]):
                            if not valid[a, b] or P[a, b] <= 0:
                                continue
                            lam, vec = np.linalg.eigh(S[a, b])
                            w, hgt = 0.45 * cell * np.abs(lam[::-1]) / P[a, b]
                            ang = np.degrees(np.arctan2(vec[1, -1], vec[0, -1]))
                            c = cmap((Pm[a, b] - lo) / (hi - lo + 1e-30))
                            ax.add_patch(Ellipse((x[a, b] / L, z[a, b] / L), w / L, hgt / L, angle=ang, color=c))
                    sm = plt.cm.ScalarMappable(cmap=cmap, norm=plt.Normalize(lo, hi))
                    fig.colorbar(sm, ax=ax, label=r"$P / (\rho_g g L)$")
                    ax.set_aspect("equal")
                ax.add_patch(
                    plt.Rectangle(
                        (-0.5, (za - 0.5 * D) / L), 1.0, D / L, fill=False, color="w" if figure == "pressure-map" else "k"
                    )
                )
                ax.set_xlim(x.min() / L, x.max() / L)
                ax.set_ylim(z.min() / L, z.max() / L)
                ax.set_xlabel("x / L (frame of the stirrer)")
                ax.set_ylabel("z / L")
                ax.set_title(f"{scn['name']}: {gname.replace('_', ' ')}")
        fig.tight_layout()
        fig.savefig(out)
        plt.close(fig)
    return out
