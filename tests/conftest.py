"""Shared fixtures. WARPDEM_TEST_DEVICE=cuda:0 runs the suite on a GPU (default: cpu)."""

import os

import pytest
import warp as wp

wp.config.quiet = True


@pytest.fixture(scope="session")
def device():
    name = os.environ.get("WARPDEM_TEST_DEVICE", "cpu")
    wp.init()
    if name.startswith("cuda") and not wp.is_cuda_available():
        pytest.skip("WARPDEM_TEST_DEVICE asks for CUDA but none is available")
    return name
