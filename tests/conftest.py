"""Shared test set-up."""

import pytest
import torch


@pytest.fixture(autouse=True)
def keep_torch_threads():
    """The play and evaluation commands set torch's thread count for the process (``--torch-threads``);
    each test gets back the count it started with."""
    threads = torch.get_num_threads()
    yield
    torch.set_num_threads(threads)
