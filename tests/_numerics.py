"""Numerical helpers shared by the tests."""

import torch


def rel(a: torch.Tensor, b: torch.Tensor) -> float:
    """Relative error ||a - b|| / ||b||."""
    return ((a - b).norm() / b.norm().clamp_min(1e-300)).item()
