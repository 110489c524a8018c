"""The fused CPU kernel of the gated delta rule (``lanav.ops.gated_delta_rule.cpu_fused``): against the naive oracle
in float64, gradients of every input included, for every checkpoint chunk; where ``chunk_gated_delta_rule`` routes
to it; and the layers giving the same forward and gradients on either CPU form."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F

from lanav import ops
from lanav.layers.delta_rule import DeltaRuleMixer
from lanav.layers.wsla import WSLAMixer
from lanav.ops import backend
from lanav.ops.gated_delta_rule.cpu_fused import CHECKPOINT_CHUNK, fused_cpu_gated_delta_rule
from lanav.ops.naive import naive_gated_delta_rule
from tests._numerics import rel


def make(B=3, T=41, H=2, K=6, V=5, seed=0, p_start=0.1, gated=True, dtype=torch.float64):
    gen = torch.Generator().manual_seed(seed)
    r = lambda *s: torch.randn(*s, generator=gen, dtype=torch.float64)  # noqa: E731
    q, k, v = r(B, T, H, K), F.normalize(r(B, T, H, K), dim=-1), r(B, T, H, V)
    g = F.logsigmoid(r(B, T, H)) / 2 if gated else None
    beta = torch.rand(B, T, H, generator=gen, dtype=torch.float64).clamp(0.05, 0.95)
    h0 = r(B, H, K, V) * 0.5
    es = torch.rand(B, T, generator=gen) < p_start
    es[0, 0] = True                      # a row whose initial state is dropped at once
    if B > 2:
        es[2] = False                    # a row without starts
    if B > 1 and T > CHECKPOINT_CHUNK:
        es[1, CHECKPOINT_CHUNK] = True   # a start on a checkpoint boundary
    cast = lambda x: None if x is None else x.to(dtype)  # noqa: E731
    return cast(q), cast(k), cast(v), cast(g), cast(beta), cast(h0), es


def grads(fn, leaves, es, w_o, w_s, final=True, outputs=True):
    o, s = fn(*leaves, es)
    loss = ((o * w_o).sum() if outputs else 0.0) + ((s * w_s).sum() if final else 0.0)
    used = [x for x in leaves if x is not None]
    got = torch.autograd.grad(loss, used, allow_unused=True)   # q does not reach the final state
    return o.detach(), s.detach(), [torch.zeros_like(x) if d is None else d for x, d in zip(used, got)]


@pytest.fixture(autouse=True)
def _auto_mode():
    yield
    ops.set_cpu_kernel("auto")


@pytest.mark.parametrize("chunk", [None, 1, 3, CHECKPOINT_CHUNK, 41, 100])
@pytest.mark.parametrize("gated", [True, False])
def test_forward_and_gradients_equal_the_naive_recurrence_fp64(chunk, gated):
    q, k, v, g, beta, h0, es = make(gated=gated)
    gen = torch.Generator().manual_seed(1)
    w_o = torch.randn(3, 41, 2, 5, generator=gen, dtype=torch.float64)
    w_s = torch.randn(3, 2, 6, 5, generator=gen, dtype=torch.float64)
    names = [n for n in "q k v g beta h0".split() if gated or n != "g"]
    for final, outputs in ((True, True), (False, True), (True, False)):   # either gradient alone, and both
        leaves = [None if x is None else x.clone().requires_grad_(True) for x in (q, k, v, g, beta, h0)]
        def fused(q, k, v, g, b, s0, es):
            return fused_cpu_gated_delta_rule(q, k, v, g, b, None, s0, es, chunk=chunk)

        def naive(q, k, v, g, b, s0, es):
            return naive_gated_delta_rule(q, k, v, g, b, None, s0, es)

        o, s, ga = grads(fused, leaves, es, w_o, w_s, final, outputs)
        o_ref, s_ref, gb = grads(naive, leaves, es, w_o, w_s, final, outputs)
        assert o.dtype == torch.float64 and s.dtype == torch.float64
        assert rel(o, o_ref) < 1e-13 and rel(s, s_ref) < 1e-13
        for name, a, b in zip(names, ga, gb):
            assert (a - b).norm() <= 1e-12 * max(float(b.norm()), 1.0), (name, final, outputs)
    # row 0 starts at t = 0: its initial state does not reach anything, so its gradient is exactly zero
    assert torch.count_nonzero(ga[-1][0]) == 0 and torch.count_nonzero(ga[-1][2]) > 0


def test_gradcheck_across_checkpoints():
    q, k, v, g, beta, h0, es = make(B=2, T=11, H=1, K=3, V=2, seed=5, p_start=0.2)
    es[1, 4] = True

    def f(q, k, v, g, beta, h0):
        return fused_cpu_gated_delta_rule(q, k, v, g, beta, 0.7, h0, es, chunk=4)

    assert torch.autograd.gradcheck(f, tuple(x.clone().requires_grad_(True) for x in (q, k, v, g, beta, h0)))


def test_float32_and_bf16_inputs_compute_in_float32():
    q, k, v, g, beta, h0, es = make(B=2, T=70, H=2, K=16, V=16, seed=3)
    o64, s64 = fused_cpu_gated_delta_rule(q, k, v, g, beta, None, h0, es)
    f32 = [x.float() for x in (q, k, v, g, beta, h0)]
    o32, s32 = fused_cpu_gated_delta_rule(*f32[:5], None, f32[5], es)
    assert o32.dtype == torch.float32 and s32.dtype == torch.float32
    assert rel(o32.double(), o64) < 1e-5 and rel(s32.double(), s64) < 1e-5
    bf = [x.bfloat16() for x in f32[:5]]
    ob, sb = fused_cpu_gated_delta_rule(*bf, None, f32[5], es)
    assert ob.dtype == torch.bfloat16 and sb.dtype == torch.float32
    assert rel(ob.double(), o64) < 3e-2
    with torch.autocast("cpu", dtype=torch.bfloat16):   # autocast does not reach inside
        oa, _ = fused_cpu_gated_delta_rule(*f32[:5], None, f32[5], es)
    assert torch.equal(oa, o32)


def test_auto_mode_routes_small_heads_to_the_fused_kernel():
    for K, want in ((16, backend.CPU_FUSED), (backend.CPU_FUSED_MAX_HEAD, backend.CPU_FUSED),
                    (backend.CPU_FUSED_MAX_HEAD * 2, backend.TORCH)):
        q, k, v, g, beta, h0, es = make(B=1, T=5, H=1, K=K, V=K)
        o, _ = ops.chunk_gated_delta_rule(q, k, v, g, beta, initial_state=h0, episode_start=es)
        assert ops.last_backend() == want, K
        assert rel(o, naive_gated_delta_rule(q, k, v, g, beta, None, h0, es)[0]) < 1e-12
    q, k, v, g, beta, h0, es = make(B=1, T=5, H=1, K=8, V=8)
    ops.chunk_gated_delta_rule(q, k, v, g, beta, memory_lean=False)     # the plain graph is the chunked form's
    assert ops.last_backend() == backend.TORCH
    ops.set_cpu_kernel("fused")
    ops.chunk_gated_delta_rule(q, k, v, g, beta, memory_lean=False)
    assert ops.last_backend() == backend.CPU_FUSED
    ops.set_cpu_kernel("torch")
    ops.chunk_gated_delta_rule(q, k, v, g, beta)
    assert ops.last_backend() == backend.TORCH
    with pytest.raises(ValueError, match=r"cpu kernel must be one of \('auto', 'torch', 'fused'\), got 'numba'"):
        ops.set_cpu_kernel("numba")
    ops.set_cpu_kernel("fused")
    with pytest.raises(RuntimeError, match="inside"):
        with backend.using_cpu_kernel("torch"):
            assert backend.cpu_kernel() == "torch"
            raise RuntimeError("inside")
    assert backend.cpu_kernel() == "fused"        # the previous mode is back, also after an error
    with pytest.raises(ValueError, match="cpu kernel must be one of"), backend.using_cpu_kernel("numba"):
        pass
    assert backend.cpu_kernel() == "fused"
    with pytest.raises(ValueError, match="chunk must be a positive int or None, got 0"):
        fused_cpu_gated_delta_rule(q, k, v, g, beta, None, None, None, chunk=0)


def test_packed_sequences_through_the_fused_kernel():
    q, k, v, g, beta, _, _ = make(B=1, T=50, seed=2)
    cu = torch.tensor([0, 7, 7, 30, 50])
    h0 = torch.randn(4, 2, 6, 5, dtype=torch.float64)
    o, s = ops.chunk_gated_delta_rule(q, k, v, g, beta, initial_state=h0, output_final_state=True, cu_seqlens=cu)
    assert ops.last_backend() == backend.CPU_FUSED
    for i in range(4):
        a, e = int(cu[i]), int(cu[i + 1])
        o_ref, s_ref = naive_gated_delta_rule(*(x[:, a:e] for x in (q, k, v, g, beta)), initial_state=h0[i:i + 1])
        if e > a:
            assert rel(o[:, a:e], o_ref) < 1e-12
        assert rel(s[i], s_ref[0]) < 1e-12


LAYERS = {"gated_deltanet": lambda: DeltaRuleMixer(32, 2, gated=True),
          "deltanet": lambda: DeltaRuleMixer(32, 2, gated=False),
          "wsla": lambda: WSLAMixer(32, 2, expand=4),
          "wsla_short_conv": lambda: WSLAMixer(32, 2, use_short_conv=True)}


@pytest.mark.parametrize("make_layer", list(LAYERS.values()), ids=list(LAYERS))
def test_layers_equal_on_both_cpu_forms_fp64(make_layer):
    """A delta-rule mixer's training forward, its final state and every parameter's gradient are the same on the
    chunked PyTorch form and on the fused kernel (float64), with episode starts and a carried state."""
    torch.manual_seed(0)
    layer = make_layer().double()
    x = torch.randn(3, 37, 32, dtype=torch.float64)
    es = torch.rand(3, 37) < 0.1
    state = {k: (v.normal_() * 0.3 if k == "S" else v) for k, v in layer.init_state(3, "cpu", torch.float64).items()}
    out = {}
    for mode in ("torch", "fused"):
        ops.set_cpu_kernel(mode)
        layer.zero_grad()
        y, st = layer(x, state, es)
        (y.square().sum() + st["S"].sum()).backward()
        assert ops.last_backend() == {"torch": backend.TORCH, "fused": backend.CPU_FUSED}[mode]
        out[mode] = (y.detach(), st["S"].detach(), {n: p.grad.clone() for n, p in layer.named_parameters()})
    (ya, sa, ga), (yb, sb, gb) = out["torch"], out["fused"]
    assert rel(yb, ya) < 1e-12 and rel(sb, sa) < 1e-12
    for n in ga:
        assert rel(gb[n], ga[n]) < 1e-10, n
