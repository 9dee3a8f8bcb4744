"""Fixtures shared across the test packages."""

import pytest


@pytest.fixture(scope="module")
def one_torch_thread():
    """torch on one thread for a module (restored afterwards): the network tests use tiny tensors,
    and on a shared CPU busy-waiting OpenMP threads made them several times slower.  Use with
    ``pytestmark = pytest.mark.usefixtures("one_torch_thread")``."""
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)
