"""The stirring experiment's main effect at CPU scale (scenarios/small/stir_deep.yaml, ~5,000
beads, ~5 min on one core): the drag during the first half turn is well above the drag after it."""

import os

import pytest

from warpdem.stirring.config import Scenario
from warpdem.stirring.runner import run_scenario

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.mark.slow
def test_drag_drops_after_the_first_half_turn(tmp_path):
    # Guillard et al. 2015, Fig. 2: after half a turn the cylinder moves in the zone it has
    # already sheared and the drag drops. Measured here (seed 1, CPU): first half turn 1.29 N
    # (38.6 rho_g g L^2 D), second half 0.76 N (22.9), a ratio of 1.7 (over 1.5 turns the last
    # half turn gives 0.71 N); per-eighth-turn values scatter by ~10 %, so a ratio above 1.3
    # is asserted. The stirrer torque balances the torque the beads
    # pass to the container (angular momentum balance, tested in test_run.py).
    scn = Scenario.from_yaml(os.path.join(ROOT, "scenarios", "small", "stir_deep.yaml"))
    summary = run_scenario(scn, str(tmp_path / "deep.h5"), device="cpu")
    assert summary["packing_fraction"] > 0.58  # the frictionless pour gives a dense bed
    assert summary["drag_first_half_turn"] > 1.3 * summary["drag_stationary"] > 0
