"""Fixtures shared across the test packages."""

import importlib.util
import os
import sys
from pathlib import Path

import pytest

TOOLS = Path(__file__).resolve().parents[1] / "tools"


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


@pytest.fixture(autouse=True)
def _no_flush_to_zero_leak():
    """Loading or training a network switches on flush-to-zero for the process
    (``omnivo.nets.runtime.flush_denormals``); switch it off after each test, so tests that need
    IEEE subnormals (hypothesis checks for them) do not depend on the order they run in."""
    yield
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.set_flush_denormal(False)


@pytest.fixture(scope="session")
def load_tool():
    """``load_tool(name)`` → the module ``tools/<name>.py`` (tools are scripts, not a package)."""
    def load(name: str):
        spec = importlib.util.spec_from_file_location(name, TOOLS / f"{name}.py")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        return module
    return load


@pytest.fixture(scope="session")
def ray_local():
    """One local Ray with 2 CPUs for the whole test session (starting one takes seconds); skipped without
    Ray (the ``cluster`` extra, which ``tools/setup_env.sh`` installs).  ``RayEngine()`` uses it as it is."""
    import logging

    ray = pytest.importorskip("ray")
    started = not ray.is_initialized()
    if started:
        os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
        ray.init(address="local", num_cpus=2, include_dashboard=False, logging_level=logging.WARNING)
    yield ray
    if started:
        ray.shutdown()
