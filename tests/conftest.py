"""Shared test setup."""

import pytest
import torch


@pytest.fixture(autouse=True, scope="session")
def _one_torch_thread():
    # The tests use tiny tensors on a shared 2-core machine: intra-op threads only add overhead there
    # (and spin against numba's renderer threads), measured at 10-25x slower with two.
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)

