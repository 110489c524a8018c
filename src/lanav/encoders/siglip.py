"""Frozen SigLIP image and text towers (the paper's f_vis and f_text), loaded from local files only.

    bundle = load_siglip("/models/siglip-base-patch16-256")        # or a hub id found in the local HF cache
    img = SiglipImageEncoder(bundle)     # rgb [B, H, W, 3] uint8 -> [B, 768] (base)
    txt = SiglipTextEncoder(bundle)      # ["chair", ...] -> [N, 768]

Nothing is downloaded unless ``allow_download=True``. Images get SigLIP's own preprocessing as the
checkpoint's ``preprocessor_config.json`` states it (resize to its size with its resampling, rescale,
normalise with its mean / std), done in torch on the model's device instead of PIL. Texts are
tokenised as SigLIP was trained: padded to ``max_length`` (64 or the model's position limit), no
attention mask; the bare category name is the prompt (OVON). Both towers return their pooled output.
The weights are frozen and run in inference mode; outputs are returned as ordinary (non-inference)
tensors so the policy can consume them under autograd.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from lanav.encoders.base import ImageEncoder, rgb_to_float

# PIL resampling codes in preprocessor configs -> torch interpolation modes
_RESAMPLE = {0: "nearest", 2: "bilinear", 3: "bicubic"}
_TEXT_MAX_LENGTH = 64  # SigLIP's training length


@dataclass
class SiglipBundle:
    """One loaded checkpoint shared by the image and text encoders."""

    path: Path
    model: nn.Module                 # transformers SiglipModel (frozen, eval)
    tokenizer: object                # a transformers tokenizer
    image_size: tuple[int, int]      # (height, width)
    image_mean: tuple[float, float, float]
    image_std: tuple[float, float, float]
    resample: str                    # torch interpolate mode
    do_resize: bool
    do_normalize: bool
    text_max_length: int


def resolve_siglip_dir(path_or_id: str | os.PathLike, allow_download: bool = False) -> Path:
    """A local checkpoint directory for ``path_or_id``; FileNotFoundError naming what was looked for.

    A path that exists must be a directory with ``config.json``. Otherwise a ``owner/name`` hub id is
    looked up in the local Hugging Face cache (``HF_HOME`` / ``HF_HUB_CACHE``), downloading only if
    ``allow_download``.
    """
    if path_or_id is None or str(path_or_id).strip() == "":
        raise FileNotFoundError(
            "SigLIP needs a checkpoint: set model.siglip_path to a local directory (or a hub id in the local HF cache)"
        )
    p = Path(path_or_id).expanduser()
    if p.exists():
        if not p.is_dir():
            raise FileNotFoundError(f"SigLIP path {str(p)!r} is a file; expected a checkpoint directory")
        if not (p / "config.json").is_file():
            raise FileNotFoundError(f"SigLIP directory {str(p)!r} has no config.json (not a transformers checkpoint)")
        return p
    text = str(path_or_id)
    looks_like_id = text.count("/") == 1 and not text.startswith((".", "/", "~"))
    if not looks_like_id:
        raise FileNotFoundError(f"SigLIP directory {text!r} does not exist")
    from huggingface_hub import snapshot_download
    from huggingface_hub.constants import HF_HUB_CACHE

    try:
        local = snapshot_download(text, local_files_only=not allow_download)
    except Exception as e:  # LocalEntryNotFoundError, RepositoryNotFoundError, network errors
        how = "and downloading failed" if allow_download else "(downloads are off: set model.siglip_allow_download=true to fetch it)"
        raise FileNotFoundError(
            f"SigLIP checkpoint {text!r} is neither a local directory nor in the local HF cache {HF_HUB_CACHE!r} {how}: {e}"
        ) from e
    return Path(local)


def _read_preprocessing(path: Path, vision_image_size: int) -> dict:
    """The checkpoint's preprocessing; SigLIP's defaults where it has no preprocessor_config.json."""
    cfg = {"image_mean": [0.5, 0.5, 0.5], "image_std": [0.5, 0.5, 0.5], "resample": 3,
           "do_resize": True, "do_normalize": True, "size": {"height": vision_image_size, "width": vision_image_size}}
    f = path / "preprocessor_config.json"
    if f.is_file():
        with open(f) as fh:
            cfg.update(json.load(fh))
    size = cfg["size"]
    if isinstance(size, int):
        size = {"height": size, "width": size}
    if "shortest_edge" in size:
        size = {"height": size["shortest_edge"], "width": size["shortest_edge"]}
    resample = _RESAMPLE.get(int(cfg.get("resample", 3)))
    if resample is None:
        raise ValueError(f"{str(f)!r}: resample {cfg.get('resample')!r} is not one of {sorted(_RESAMPLE)} (PIL codes)")
    return {"image_size": (int(size["height"]), int(size["width"])), "image_mean": tuple(map(float, cfg["image_mean"])),
            "image_std": tuple(map(float, cfg["image_std"])), "resample": resample,
            "do_resize": bool(cfg.get("do_resize", True)), "do_normalize": bool(cfg.get("do_normalize", True))}


_BUNDLES: dict[tuple[str, str], SiglipBundle] = {}


def load_siglip(path_or_id: str | os.PathLike, allow_download: bool = False, device="cpu") -> SiglipBundle:
    """Load (once per process and device) a SigLIP checkpoint's model, tokenizer and preprocessing."""
    path = resolve_siglip_dir(path_or_id, allow_download)
    key = (str(path.resolve()), str(torch.device(device)))
    if key in _BUNDLES:
        return _BUNDLES[key]
    from transformers import AutoTokenizer, SiglipModel

    model = SiglipModel.from_pretrained(str(path), local_files_only=True)
    model.requires_grad_(False).eval().to(device)
    try:
        tokenizer = AutoTokenizer.from_pretrained(str(path), local_files_only=True)
    except Exception as e:
        raise FileNotFoundError(
            f"SigLIP directory {str(path)!r}: its tokenizer could not be loaded ({type(e).__name__}: {e}). "
            "Stock SigLIP tokenizers need the 'sentencepiece' package (pip install 'lanav[siglip]' or pip install sentencepiece)."
        ) from e
    pre = _read_preprocessing(path, int(model.config.vision_config.image_size))
    max_len = min(_TEXT_MAX_LENGTH, int(model.config.text_config.max_position_embeddings))
    bundle = SiglipBundle(path=path, model=model, tokenizer=tokenizer, text_max_length=max_len, **pre)
    _BUNDLES[key] = bundle
    return bundle


def preprocess_images(rgb: Tensor, bundle: SiglipBundle) -> Tensor:
    """rgb [B, H, W, 3] (uint8, or float 0..1) -> pixel_values [B, 3, h, w] as SigLIP's processor makes them."""
    x = rgb_to_float(rgb)
    if bundle.do_resize and tuple(x.shape[-2:]) != bundle.image_size:
        antialias = bundle.resample in ("bilinear", "bicubic")
        x = F.interpolate(x, size=bundle.image_size, mode=bundle.resample, antialias=antialias,
                          **({} if bundle.resample == "nearest" else {"align_corners": False}))
        x = x.clamp_(0.0, 1.0)  # bicubic overshoots; PIL's uint8 output is clipped the same way
    if bundle.do_normalize:
        mean = torch.tensor(bundle.image_mean, device=x.device, dtype=x.dtype).view(1, 3, 1, 1)
        std = torch.tensor(bundle.image_std, device=x.device, dtype=x.dtype).view(1, 3, 1, 1)
        x = (x - mean) / std
    return x


class SiglipImageEncoder(ImageEncoder):
    """Frozen SigLIP vision tower: rgb [B, H, W, 3] -> pooled features [B, hidden] (768 for base)."""

    trainable = False

    def __init__(self, bundle: SiglipBundle, batch_size: int = 64):
        super().__init__()
        self.bundle = bundle
        self.vision = bundle.model.vision_model
        self.out_dim = int(bundle.model.config.vision_config.hidden_size)
        self.batch_size = int(batch_size)

    def train(self, mode: bool = True):
        return super().train(False)  # always in eval mode (frozen)

    def forward(self, rgb: Tensor) -> Tensor:
        p = next(self.vision.parameters())
        outs = []
        with torch.inference_mode():
            for i in range(0, rgb.shape[0], self.batch_size):
                px = preprocess_images(rgb[i:i + self.batch_size].to(p.device), self.bundle).to(p.dtype)
                outs.append(self.vision(pixel_values=px).pooler_output.float())
        out = torch.cat(outs) if outs else torch.zeros(0, self.out_dim, device=p.device)
        return out.clone()  # an ordinary tensor again, usable under autograd


class SiglipTextEncoder:
    """Frozen SigLIP text tower: strings -> pooled features [N, hidden] (768 for base)."""

    def __init__(self, bundle: SiglipBundle):
        self.bundle = bundle
        self.text = bundle.model.text_model
        tc = bundle.model.config.text_config
        self.out_dim = int(getattr(tc, "projection_size", None) or tc.hidden_size)

    def encode(self, texts: list[str]) -> Tensor:
        texts = list(texts)
        if not texts:
            return torch.zeros(0, self.out_dim)
        p = next(self.text.parameters())
        tok = self.bundle.tokenizer(texts, padding="max_length", max_length=self.bundle.text_max_length,
                                    truncation=True, return_tensors="pt")
        with torch.inference_mode():
            out = self.text(input_ids=tok["input_ids"].to(p.device)).pooler_output.float()
        return out.clone().cpu()
