"""The README's Python example runs as written (so the documentation cannot rot)."""

import os
import re

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_readme_api_example_runs(capsys):
    text = open(os.path.join(ROOT, "README.md")).read()
    block = re.search(r"## Python API\n\n```python\n(.*?)```", text, re.S).group(1)
    ns = {}
    exec(compile(block, "README.md", "exec"), ns)
    sim = ns["sim"]
    assert sim.model.particle_count == len(ns["positions"]) > 700 and sim.step_count == 40_000
    assert sim.model.mesh_tri_count == 832
    # the beads settled onto the floor: all above it, the lowest resting on it within 1 % of d
    z = ns["x"][:, 2]
    assert z.min() > 0 and abs(z.min() - 1e-3) < 2e-5
    assert ns["drag"] > 0 and sim.diagnostics()["contacts_mesh"] > 0  # the stirrer is in the bed, turning
    assert "drag" in capsys.readouterr().out
