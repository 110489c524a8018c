"""Learning-rate and mixing schedules, as pure functions of the update index.

Pure functions (no optimiser state) so that a resumed run recomputes exactly the value an
uninterrupted run had at the same update: nothing to save but the update counter.

PPO fine-tuning after DAgger follows the PIRLNav / OVON recipe: the critic is warmed up first while
the actor is frozen (its lr is 0), then the actor is warmed up, and both decay linearly to 0 over the
stage. ``warmup_factor`` is the multiplier each parameter group's lr gets.
"""

from __future__ import annotations


def linear_decay(update: int, total_updates: int, enabled: bool = True) -> float:
    """1 at update 0, falling linearly to 0 at ``total_updates`` (1 always when disabled)."""
    if not enabled or total_updates <= 0:
        return 1.0
    return max(0.0, 1.0 - update / float(total_updates))


def warmup_factor(update: int, warmup_start: int, full_start: int) -> float:
    """0 before ``warmup_start``, a linear ramp 0 -> 1 up to ``full_start``, then 1.

    With ``warmup_start == full_start == 0`` the factor is 1 from the first update (no warm-up).
    """
    if full_start < warmup_start:
        raise ValueError(f"full_start ({full_start}) must be >= warmup_start ({warmup_start})")
    if update >= full_start:
        return 1.0
    if update < warmup_start:
        return 0.0
    return (update - warmup_start) / float(full_start - warmup_start)


def dagger_beta(update: int, beta0: float, decay: float) -> float:
    """Probability of executing the expert's action instead of the student's sample at ``update``:
    ``beta0 * decay ** update`` (OVON's DAgger: beta0 = 0, the student always drives)."""
    if not 0.0 <= beta0 <= 1.0:
        raise ValueError(f"DAgger beta must be in [0, 1], got {beta0}")
    if not 0.0 <= decay <= 1.0:
        raise ValueError(f"DAgger beta_decay must be in [0, 1], got {decay}")
    return beta0 * decay ** update
