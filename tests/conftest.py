"""Shared fixtures. Every engine test that takes `device` runs once per available device: the
CPU, and cuda:0 where warp sees a GPU. WARPDEM_TEST_DEVICE=cuda:0 (or cpu) runs them on that
device only."""

import os

import pytest
import warp as wp

wp.config.log_level = wp.LOG_WARNING


def _devices() -> list[str]:
    name = os.environ.get("WARPDEM_TEST_DEVICE")
    if name:
        return [name]
    wp.init()
    return ["cpu"] + (["cuda:0"] if wp.is_cuda_available() else [])


@pytest.fixture(scope="session", params=_devices())
def device(request):
    name = request.param
    wp.init()
    if name.startswith("cuda") and not wp.is_cuda_available():
        pytest.skip("WARPDEM_TEST_DEVICE asks for CUDA but none is available")
    return name
