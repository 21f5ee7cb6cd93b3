"""Shared test set-up."""

import os
import tempfile

import pytest
import torch

# a game in a window is recorded by default (tank.play): the tests' games go to a folder of their own
os.environ["TANK_GAMES_DIR"] = tempfile.mkdtemp(prefix="tank-test-games-")


@pytest.fixture(autouse=True)
def keep_torch_threads():
    """The play and evaluation commands set torch's thread count for the process (``--torch-threads``);
    each test gets back the count it started with."""
    threads = torch.get_num_threads()
    yield
    torch.set_num_threads(threads)


@pytest.fixture
def float64():
    """Compute in float64 (tensors made without a dtype, and the networks). For tests that compare two forms of
    one computation: they sum the same products in another order, and Adam's first steps divide each gradient by
    its own size (plus eps 1e-8), so a float32 rounding difference in a gradient near zero can move a parameter
    by up to lr, on some CPUs' kernels and not others. In float64 the same reordering stays below 1e-12 of a
    value, and parameters agree to 1e-8 even through Adam's division."""
    default = torch.get_default_dtype()
    torch.set_default_dtype(torch.float64)
    yield
    torch.set_default_dtype(default)
