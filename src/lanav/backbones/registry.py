"""Build any of the six policy backbones by name: ``build(name, d_model=512, n_layers=4, **options)``.

Options (anything else raises ValueError naming the accepted ones):

=================== =========== ====================================================================
option              default     meaning
=================== =========== ====================================================================
num_heads           8 / 4       attention heads (8 for the Transformer as DAgRL, 4 for the LA family)
mlp_hidden          2*d         SwiGLU hidden width (1024 at d=512, DAgRL's); not used by the GRU
context_length      100 / None  Transformer: the attention window l. Recurrent backbones (GRU and the
                                LA family) do not use a window; the value, if given, is recorded as
                                ``backbone.context_length`` for trainers / evaluators
use_short_conv      False       LA family: causal depthwise conv (kernel 4) on q/k/v (fla's default on,
                                the paper's S1 equations have none)
expand              4           WSLA: sub-heads per head E
weighting           "learned"   WSLA: readout weights over sub-heads, "learned" or "uniform"
norm                "head"      WSLA: output RMSNorm per head ("head", as Gated DeltaNet) or over d ("model")
acting              "kv_cache"  Transformer acting form: "kv_cache" or "recompute" (see transformer.py)
rope_theta          10000.0     Transformer: RoPE base
=================== =========== ====================================================================

The linear-attention mixers (``lanav.layers.linear_attention``, ``delta_rule``, ``wsla``) are imported
only when such a backbone is built.
"""

from __future__ import annotations

from typing import Any

from lanav.backbones.base import Backbone

BACKBONES: tuple[str, ...] = ("gru", "transformer", "linear_transformer", "deltanet", "gated_deltanet", "wsla")

_LA = {"num_heads": 4, "mlp_hidden": None, "context_length": None, "use_short_conv": False}
OPTIONS: dict[str, dict[str, Any]] = {
    "gru": {"context_length": None},
    "transformer": {"num_heads": 8, "mlp_hidden": None, "context_length": 100, "acting": "kv_cache", "rope_theta": 10000.0},
    "linear_transformer": dict(_LA),
    "deltanet": dict(_LA),
    "gated_deltanet": dict(_LA),
    "wsla": {**_LA, "expand": 4, "weighting": "learned", "norm": "head"},
}

_INT_OPTIONS = ("num_heads", "mlp_hidden", "context_length", "expand")


def _check(name: str, d_model: int, n_layers: int, options: dict[str, Any]) -> dict[str, Any]:
    if name not in OPTIONS:
        raise ValueError(f"unknown backbone {name!r}; known backbones: {', '.join(BACKBONES)}")
    for what, v in (("d_model", d_model), ("n_layers", n_layers)):
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise ValueError(f"{what} must be a positive int, got {v!r}")
    unknown = sorted(set(options) - set(OPTIONS[name]))
    if unknown:
        raise ValueError(
            f"unknown option(s) {unknown} for backbone {name!r}; accepted: {sorted(OPTIONS[name])}"
        )
    opts = {**OPTIONS[name], **options}
    for k in _INT_OPTIONS:
        v = opts.get(k)
        if k in opts and v is not None and (isinstance(v, bool) or not isinstance(v, int) or v < 1):
            raise ValueError(f"option {k} must be a positive int, got {v!r}")
    if "use_short_conv" in opts and not isinstance(opts["use_short_conv"], bool):
        raise ValueError(f"option use_short_conv must be a bool, got {opts['use_short_conv']!r}")
    if name == "wsla" and opts["weighting"] not in ("learned", "uniform"):
        raise ValueError(f"option weighting must be 'learned' or 'uniform', got {opts['weighting']!r}")
    if name == "wsla" and opts["norm"] not in ("head", "model"):
        raise ValueError(f"option norm must be 'head' or 'model', got {opts['norm']!r}")
    if "num_heads" in opts and d_model % opts["num_heads"] != 0:
        raise ValueError(f"d_model={d_model} must be divisible by num_heads={opts['num_heads']}")
    return opts


def resolved_options(name: str, d_model: int = 512, n_layers: int = 4, **options) -> dict[str, Any]:
    """The full option dict ``build`` would use (defaults filled in, mlp_hidden resolved)."""
    opts = _check(name, d_model, n_layers, options)
    if "mlp_hidden" in opts and opts["mlp_hidden"] is None:
        opts["mlp_hidden"] = 2 * d_model
    return opts


def build(name: str, d_model: int = 512, n_layers: int = 4, **options) -> Backbone:
    """A backbone by name (one of ``BACKBONES``) with the options above."""
    opts = resolved_options(name, d_model, n_layers, **options)
    if name == "gru":
        from lanav.backbones.gru import GRUBackbone

        return GRUBackbone(d_model, n_layers, context_length=opts["context_length"])
    if name == "transformer":
        from lanav.backbones.transformer import TransformerBackbone

        return TransformerBackbone(d_model, n_layers, **opts)

    from lanav.backbones.stack import BlockStack

    H, conv = opts["num_heads"], opts["use_short_conv"]
    if name == "linear_transformer":
        from lanav.layers.linear_attention import LinearAttentionMixer

        def factory(i):
            return LinearAttentionMixer(d_model, H, layer_idx=i, use_short_conv=conv)
        tag = f"H={H},conv={int(conv)}"
    elif name in ("deltanet", "gated_deltanet"):
        from lanav.layers.delta_rule import DeltaRuleMixer

        gated = name == "gated_deltanet"

        def factory(i):
            return DeltaRuleMixer(d_model, H, layer_idx=i, gated=gated, use_short_conv=conv)
        tag = f"H={H},conv={int(conv)}"
    else:  # wsla
        from lanav.layers.wsla import WSLAMixer

        E, weighting, norm = opts["expand"], opts["weighting"], opts["norm"]

        def factory(i):
            return WSLAMixer(d_model, H, layer_idx=i, expand=E, weighting=weighting, norm=norm, use_short_conv=conv)
        tag = f"H={H},E={E},conv={int(conv)}"
    return BlockStack(name, d_model, n_layers, factory, opts["mlp_hidden"], kind_tag=tag,
                      context_length=opts["context_length"])
