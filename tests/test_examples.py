"""python -m warpdem.examples NAME runs each example (with small sizes)."""

import subprocess
import sys

import pytest


def _run(*args):
    out = subprocess.run([sys.executable, "-m", "warpdem.examples", *args], capture_output=True, text=True, timeout=1200)
    assert out.returncode == 0, out.stdout + out.stderr
    return out.stdout


def test_contact_model():
    text = _run("contact_model", "--steps-per-contact", "60")
    assert "particle-particle" in text and "particle-cylinder" in text and "restitution" in text


@pytest.mark.slow
def test_demo():
    text = _run("demo", "--device", "cpu", "--beads", "300", "--turns", "0.125", "--settle", "0.01")
    assert "drag F = 4 M_z / L" in text and "done in" in text


def test_unknown_example():
    out = subprocess.run([sys.executable, "-m", "warpdem.examples", "nothing"], capture_output=True, text=True, timeout=300)
    assert out.returncode == 2 and "demo, contact_model" in out.stderr
