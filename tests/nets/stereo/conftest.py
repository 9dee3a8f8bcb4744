"""The stereo network tests run torch on one thread: their tensors are tiny, and on a shared CPU
busy-waiting OpenMP threads made them several times slower (restored after each test)."""

import pytest
import torch


@pytest.fixture(autouse=True, scope="module")
def one_torch_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)
