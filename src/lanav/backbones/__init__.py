"""Policy backbones behind one interface (``Backbone``: initial_state / forward / step) and their cost.

    from lanav.backbones import build, BACKBONES
    bb = build("wsla", d_model=512, n_layers=4)
"""

from lanav.backbones.base import Backbone
from lanav.backbones.registry import BACKBONES, OPTIONS, build, resolved_options
from lanav.backbones.state import State

__all__ = ["BACKBONES", "OPTIONS", "Backbone", "State", "build", "resolved_options"]
