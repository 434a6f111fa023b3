"""warpdem against LIGGGHTS 3.8 (`pair gran model hertz tangential history`, `fix wall/gran`) on
the stored impacts of tests/liggghts/reference (issue 17; how they are made: tests/liggghts/README.md).

Each stored case is rebuilt in warpdem on the CPU with the same parameters, the same initial
state and the same time step (dt = T_R/20), run step by step, and measured by the same function
as the LIGGGHTS dump (tests/liggghts/cases.py: rebound velocity and spin, normal restitution,
contact duration from the interpolated zero crossings of the overlap, peak overlap and peak
contact force over the sampled steps). LIGGGHTS is not needed here.

Why the tolerance is tight: both codes integrate the same law (for walls and meshes too: the
contact point at r - delta/2, kernels/walls.py `wall_contact`) with the same velocity-Verlet
scheme and the same dt, so the time-discretisation error (~(dt/t_c)^2: 47 to 261 steps per
contact here, 1.5e-5 to 4.5e-4) is the same in both and cancels; what remains is round-off,
warpdem's float32 forces (velocities, spins, positions and radii are float64). One tolerance,
1e-5 relative to the LIGGGHTS value, for every case and quantity (issue 17 asked 1e-5 at 5 MPa,
1e-4 head-on and 3e-4 oblique at 70 GPa); measured: every case within 2e-7. At 70 GPa a looser
one would not see the lever arm (r - delta instead of r - delta/2 moves the rebound by 2e-4 to
5e-4), float32 velocities (the belt's velocity after 19k steps: 1.8e-4) nor float32 radii
(the _r1mm cases: up to 7e-4).
"""

import math
import sys
from pathlib import Path

import numpy as np
import pytest

import warpdem as wd

sys.path.insert(0, str(Path(__file__).resolve().parent / "liggghts"))
import cases as C  # noqa: E402
import make_references as MR  # noqa: E402
import warpdem_runner as W  # noqa: E402

REFS = W.load_references()
PAIRS = sorted(k for k, r in REFS.items() if r["case"]["kind"] == "pair")
# plane wall, mesh face, mesh edge, mesh vertex
WALLS = sorted(k for k, r in REFS.items() if r["case"]["kind"] != "pair" and not r["case"].get("persistent"))
BELTS = sorted(k for k, r in REFS.items() if r["case"].get("persistent"))
TOL = 1e-5
IMPACT_KEYS = ("restitution", "t_contact", "delta_max", "f_max", "vn", "vt", "spin")

_cache = {}


def warpdem_measure(name):
    if name not in _cache:
        _cache[name] = W.measure(REFS[name]["case"], "cpu")
    return _cache[name]


def test_references_present_and_from_liggghts():
    # the stored set: every case of cases.all_cases() has a reference made by LIGGGHTS 3.8
    names = {c["name"] for c in C.all_cases()}
    assert names == set(REFS), "run python tests/liggghts/make_references.py (README.md)"
    for ref in REFS.values():
        assert ref["liggghts"]["version"].startswith("LIGGGHTS (Version LIGGGHTS-PUBLIC 3.8")
    assert any(r["case"]["radius"] == C.R_NOMINAL for r in REFS.values())


@pytest.mark.parametrize("name", sorted(REFS))
def test_case_parameters_match_warpdem(name):
    # dt = T_R/20 with T_R as warpdem computes it, and the input LIGGGHTS ran is the one the
    # generator writes for the stored case (the generator needs no LIGGGHTS to run)
    case = REFS[name]["case"]
    assert case["dt"] == pytest.approx(wd.rayleigh_time(case["radius"], case["density"], case["E"], case["nu"]) / 20, rel=1e-12)
    text = MR.liggghts_input(case, f"{name}.stl")
    assert "pair_style gran model hertz tangential history" in text
    assert f"timestep {case['dt']!r}" in text and f"run {case['steps']}" in text
    if case["kind"] != "pair":
        assert "wall/gran model hertz tangential history" in text


@pytest.mark.parametrize("name", PAIRS)
def test_pair_impact_matches_liggghts(name):
    # head on and oblique, R rounded to float32 and R = 1 mm (_r1mm: float64 radii): normal
    # restitution, contact duration, peak overlap, peak contact force, and the rebound
    # velocities and spins of both beads (the tangential ones of a head-on impact are exactly
    # zero in both codes: abs 1e-12)
    L = REFS[name]["measured"]
    M = warpdem_measure(name)
    for k in IMPACT_KEYS + ("vt1", "spin1"):
        assert M[k] == pytest.approx(L[k], rel=TOL, abs=1e-12), k
    assert M["steps_in_contact"] == L["steps_in_contact"]


@pytest.mark.parametrize("name", WALLS)
def test_wall_and_mesh_impact_matches_liggghts(name):
    # plane wall, mesh face, mesh edge, mesh vertex: every measured quantity, the tangential
    # rebound velocity and the spin included (the contact point at r - delta/2, as LIGGGHTS;
    # the vertex impact's normal turns as the bead slides, so its normal rebound depends on
    # the tangential force too)
    L = REFS[name]["measured"]
    M = warpdem_measure(name)
    for k in IMPACT_KEYS:
        assert M[k] == pytest.approx(L[k], rel=TOL), k
    assert M["steps_in_contact"] == L["steps_in_contact"]


@pytest.mark.parametrize("name", BELTS)
def test_moving_belt_matches_liggghts(name):
    # a bead set down (touching) on a translating mesh: sliding, spin-up, then (5 MPa, 12 ms)
    # rolling at 2/7 of the belt speed; velocity and spin at 8 times, mean tangential force,
    # final and peak overlap. At 70 GPa (19k steps of 52 ns) it needs float64 velocities; the
    # _r1mm twin float64 radii (with R = 1 mm in float32 the bead touches at step 0 and keeps
    # the tangential damping kick of that step in its velocity: 6e-3)
    L = REFS[name]["measured"]
    M = warpdem_measure(name)
    np.testing.assert_allclose(M["vt"], L["vt"], rtol=TOL)
    np.testing.assert_allclose(M["spin"], L["spin"], rtol=TOL)
    for k in ("ft_mean", "delta_end", "delta_max"):
        assert M[k] == pytest.approx(L[k], rel=TOL), k


def test_measurement_sees_the_contact():
    # the measurement itself: an elastic head-on impact lasts about the Hertz time (the
    # interpolated duration against 2.868 (m*^2/(R* Y*^2 v))^(1/5): 2 % at 60 steps per contact)
    case = REFS["pair_headon_5MPa_nu0.3_e1"]["case"]
    L = REFS["pair_headon_5MPa_nu0.3_e1"]["measured"]
    y = case["E"] / (2 * (1 - case["nu"] ** 2))
    m = case["density"] * 4 / 3 * math.pi * case["radius"] ** 3
    tc = 2.868 * ((m / 2) ** 2 / (case["radius"] / 2 * y**2 * C.V_IMPACT)) ** 0.2
    assert L["t_contact"] == pytest.approx(tc, rel=0.02)
    assert L["restitution"] == pytest.approx(1.0, abs=1e-4)


def table():
    """The differences warpdem - LIGGGHTS of every case, relative to the LIGGGHTS value."""
    keys = IMPACT_KEYS
    print(f"{'case':36s} " + " ".join(f"{k:>11s}" for k in keys))
    for name in PAIRS + WALLS:
        L, M = REFS[name]["measured"], warpdem_measure(name)
        row = [(M[k] - L[k]) / abs(L[k]) if L[k] else M[k] - L[k] for k in keys]
        print(f"{name:36s} " + " ".join(f"{x:+11.2e}" for x in row))
    for name in BELTS:
        L, M = REFS[name]["measured"], warpdem_measure(name)
        dv = np.max(np.abs(np.array(M["vt"]) / np.array(L["vt"]) - 1))
        dw = np.max(np.abs(np.array(M["spin"]) / np.array(L["spin"]) - 1))
        print(
            f"{name:36s} max |rel| vt(t) {dv:.2e}  spin(t) {dw:.2e}  ft_mean {(M['ft_mean'] / L['ft_mean'] - 1):+.2e}"
            f"  delta_end {(M['delta_end'] / L['delta_end'] - 1):+.2e}  delta_max {(M['delta_max'] / L['delta_max'] - 1):+.2e}"
        )


if __name__ == "__main__":
    table()  # python tests/test_liggghts.py
