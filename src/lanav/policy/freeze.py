"""Which of a policy's parameters a list of module names (``ppo.frozen_modules``) freezes.

    params = module_parameters(policy, ["prev_action_embed"])

One mechanism for every PPO trainer that freezes modules as OVON does in RL (the previous-action
embedding; with a trainable CNN also ``image_encoder``): LANav's own trainer (``lanav.train.trainer``)
and habitat-baselines' through ``lanav.habitat.baselines.policy``.
"""

from __future__ import annotations

from typing import Iterable

from torch import nn


def module_parameters(policy: nn.Module, names: Iterable[str]) -> list[nn.Parameter]:
    """The parameters of ``policy``'s attributes ``names`` (modules), each once, in name order; a
    ValueError naming the policy's child modules for a name that is not one of them."""
    out: list[nn.Parameter] = []
    seen: set[int] = set()
    for name in names:
        m = getattr(policy, name, None)
        if not isinstance(m, nn.Module):
            known = [n for n, _ in policy.named_children()]
            raise ValueError(f"ppo.frozen_modules names {name!r}, which is not a module of the policy "
                             f"(its trainable modules: {known})")
        for p in m.parameters():
            if id(p) not in seen:
                seen.add(id(p))
                out.append(p)
    return out
