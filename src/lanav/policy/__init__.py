"""The LANav policy (paper eq. 3-6): encoders, fusion, backbone, action and critic heads."""

from lanav.policy.inputs import PolicyInputs
from lanav.policy.lanav_policy import ActOutput, EvalOutput, LANavPolicy, build_backbone

__all__ = ["LANavPolicy", "PolicyInputs", "ActOutput", "EvalOutput", "build_backbone"]
