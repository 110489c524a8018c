"""Image and text encoders of the policy: frozen SigLIP (the paper) or the offline default
(a small trainable CNN + frozen MiniLM text). ``build_image_encoder`` / ``build_text_encoder`` pick
them from a ``lanav.config.ModelConfig``; output sizes come from the encoder, and the policy's fusion
projection adapts to them.
"""

from __future__ import annotations

from lanav.encoders.base import ImageEncoder, TextEncoder, rgb_to_float
from lanav.encoders.text import CachedTextEncoder, HashTextEncoder

__all__ = ["ImageEncoder", "TextEncoder", "CachedTextEncoder", "HashTextEncoder", "rgb_to_float",
           "build_image_encoder", "build_text_encoder"]


def build_image_encoder(model_cfg, device="cpu", goal_dim: int = 0) -> ImageEncoder:
    """``model_cfg.image_encoder``: "cnn" (trainable) | "aligned" (frozen, the MiniLM-aligned tower of
    lanav.encoders.aligned, from ``model_cfg.aligned_path`` or the shipped file) | "siglip" (frozen,
    from ``model_cfg.siglip_path``).
    ``goal_dim``: the goal embedding's size, used when ``model_cfg.cnn.goal_film`` conditions the CNN."""
    kind = model_cfg.image_encoder
    if kind == "cnn":
        from lanav.encoders.cnn import CNNImageEncoder

        c = model_cfg.cnn
        if c.goal_film and goal_dim < 1:
            raise ValueError(f"model.cnn.goal_film needs the goal embedding's size, got goal_dim={goal_dim}")
        return CNNImageEncoder(c.channels, c.kernel_sizes, c.strides, c.out_dim, c.norm, c.pool,
                               goal_dim if c.goal_film else 0)
    if getattr(model_cfg.cnn, "goal_film", False):
        raise ValueError(f"model.cnn.goal_film conditions the offline CNN only; image_encoder is {kind!r}")
    if kind == "aligned":
        from lanav.encoders.aligned import DEFAULT_FILE, AlignedImageEncoder, load_tower

        if goal_dim and goal_dim != 384:
            raise ValueError(f"model.image_encoder 'aligned' is aligned to MiniLM's 384-d texts; the text encoder "
                             f"gives {goal_dim}-d embeddings (use model.text_encoder=minilm)")
        tower, _ = load_tower(getattr(model_cfg, "aligned_path", None) or DEFAULT_FILE, device)
        return AlignedImageEncoder(tower, getattr(model_cfg, "aligned_features", "pooled"))
    if kind == "siglip":
        from lanav.encoders.siglip import SiglipImageEncoder, load_siglip

        bundle = load_siglip(model_cfg.siglip_path, model_cfg.siglip_allow_download, device)
        return SiglipImageEncoder(bundle, model_cfg.siglip_batch_size)
    raise ValueError(f"model.image_encoder must be 'cnn', 'aligned' or 'siglip', got {kind!r}")


def build_text_encoder(model_cfg, device="cpu") -> TextEncoder:
    """``model_cfg.text_encoder``: "minilm" (offline default) | "siglip" | "hash" (weight-free, tests)."""
    kind = model_cfg.text_encoder
    if kind == "minilm":
        from lanav.encoders.text import MiniLMAdapter

        return MiniLMAdapter()
    if kind == "siglip":
        from lanav.encoders.siglip import SiglipTextEncoder, load_siglip

        return SiglipTextEncoder(load_siglip(model_cfg.siglip_path, model_cfg.siglip_allow_download, device))
    if kind == "hash":
        return HashTextEncoder(model_cfg.text_dim)
    raise ValueError(f"model.text_encoder must be 'minilm', 'siglip' or 'hash', got {kind!r}")
