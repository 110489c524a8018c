"""lanav.ops gated delta rule: chunked form vs token recurrence vs the naive oracle vs fla's naive references.

Every test runs twice, once per CPU form of ``chunk_gated_delta_rule`` (the chunked PyTorch form and the fused
numba kernel, ``ops.set_cpu_kernel``), except those about the chunked form's own internals (``CHUNKED_ONLY``);
tests/ops/test_cpu_fused.py has the fused kernel's own tests.
"""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F

from lanav import ops
from lanav.ops import backend, naive
from lanav.ops import fla_glue
from tests._numerics import rel

CHUNKED_ONLY = {"test_memory_lean_backward_equals_plain_graph_fp64", "test_memory_lean_saves_less_than_plain_graph"}


def pytest_generate_tests(metafunc):
    if "cpu_kernel" in metafunc.fixturenames:
        kernels = ["torch"] if metafunc.function.__name__ in CHUNKED_ONLY else ["torch", "fused"]
        metafunc.parametrize("cpu_kernel", kernels)


@pytest.fixture(autouse=True)
def _kernel(cpu_kernel):
    with backend.using_cpu_kernel(cpu_kernel):
        yield cpu_kernel


def make(B=3, T=45, H=2, K=8, V=6, dtype=torch.float64, seed=0, p_start=0.08, gated=True, strong=False):
    gen = torch.Generator().manual_seed(seed)
    r = lambda *s: torch.randn(*s, generator=gen, dtype=torch.float64)  # noqa: E731
    q = r(B, T, H, K)
    k = F.normalize(r(B, T, H, K), dim=-1)
    v = r(B, T, H, V)
    beta = torch.rand(B, T, H, generator=gen, dtype=torch.float64).clamp(0.05, 0.95)
    div = 0.3 if strong else 4.0
    g = F.logsigmoid(r(B, T, H)) / div if gated else None
    h0 = r(B, H, K, V) * 0.5
    es = torch.rand(B, T, generator=gen) < p_start
    if B > 1:
        es[1, 0] = True  # a row that starts at t = 0: its initial state must be ignored
    if B > 2:
        es[2] = False  # a row without starts
    cast = lambda x: None if x is None else x.to(dtype)  # noqa: E731
    return cast(q), cast(k), cast(v), cast(g), cast(beta), cast(h0), es


@pytest.mark.parametrize("gated", [True, False])
@pytest.mark.parametrize("dtype,tol", [(torch.float64, 1e-10), (torch.float32, 1e-5)])
def test_chunk_and_recurrent_match_naive(gated, dtype, tol):
    q, k, v, g, beta, h0, es = make(dtype=dtype, gated=gated)
    o_ref, s_ref = naive.naive_gated_delta_rule(q, k, v, g, beta, initial_state=h0, episode_start=es)
    for C in (16, 32, 64):  # T=45 is not a multiple of any of them
        o, s = ops.chunk_gated_delta_rule(q, k, v, g, beta, initial_state=h0, output_final_state=True,
                                          episode_start=es, chunk_size=C)
        assert o.dtype == dtype and s.dtype == dtype
        assert rel(o, o_ref) < tol and rel(s, s_ref) < tol, C
    o, s = ops.fused_recurrent_gated_delta_rule(q, k, v, g, beta, initial_state=h0, output_final_state=True,
                                                episode_start=es)
    assert rel(o, o_ref) < tol and rel(s, s_ref) < tol


def test_strong_decay_and_many_starts_fp64():
    q, k, v, g, beta, h0, es = make(T=70, strong=True, p_start=0.3, seed=3)
    o_ref, s_ref = naive.naive_gated_delta_rule(q, k, v, g, beta, initial_state=h0, episode_start=es)
    o, s = ops.chunk_gated_delta_rule(q, k, v, g, beta, initial_state=h0, output_final_state=True,
                                      episode_start=es, chunk_size=16)
    assert rel(o, o_ref) < 1e-10 and rel(s, s_ref) < 1e-10


def test_no_final_state_unless_asked_and_default_scale():
    q, k, v, g, beta, h0, es = make(B=1, T=5)
    o, s = ops.chunk_gated_delta_rule(q, k, v, g, beta)
    assert s is None
    o2, _ = ops.chunk_gated_delta_rule(q, k, v, g, beta, scale=q.shape[-1] ** -0.5)
    assert torch.equal(o, o2)
    o3, _ = ops.chunk_gated_delta_rule(q, k, v, g, beta, scale=1.0)
    assert not torch.allclose(o, o3)


def test_matches_fla_naive_references_fp32():
    fla_naive = pytest.importorskip("fla.ops.gated_delta_rule.naive")
    q, k, v, g, beta, h0, _ = make(B=2, T=50, dtype=torch.float32)
    o_rec, s_rec = fla_naive.naive_recurrent_gated_delta_rule(q, k, v, beta, g, initial_state=h0,
                                                              output_final_state=True)
    o_chk, s_chk = fla_naive.naive_chunk_gated_delta_rule(q, k, v, g, beta, chunk_size=16, initial_state=h0,
                                                          output_final_state=True)
    o, s = ops.chunk_gated_delta_rule(q, k, v, g, beta, initial_state=h0, output_final_state=True, chunk_size=32)
    for ref_o, ref_s in ((o_rec, s_rec), (o_chk, s_chk)):
        assert rel(o, ref_o) < 1e-5 and rel(s, ref_s) < 1e-5


def test_deltanet_matches_fla_delta_rule_recurrence():
    fla_dr = pytest.importorskip("fla.ops.delta_rule.naive")
    q, k, v, _, beta, h0, _ = make(B=2, T=40, dtype=torch.float32, gated=False)
    tr = lambda x: x.transpose(1, 2).contiguous()  # noqa: E731  fla's naive delta rule is [B, H, T, D]
    o_ref, s_ref = fla_dr.delta_rule_recurrence(tr(q), tr(k), tr(v), tr(beta), initial_state=h0.clone())
    o, s = ops.chunk_gated_delta_rule(q, k, v, None, beta, initial_state=h0, output_final_state=True)
    assert rel(o, tr(o_ref)) < 1e-5 and rel(s, s_ref) < 1e-5


def test_fla_naive_per_episode_segments():
    """Each episode segment of a row equals fla's naive recurrence run on that segment alone."""
    fla_naive = pytest.importorskip("fla.ops.gated_delta_rule.naive")
    q, k, v, g, beta, h0, es = make(B=3, T=60, dtype=torch.float32, p_start=0.1, seed=5)
    o, s = ops.chunk_gated_delta_rule(q, k, v, g, beta, initial_state=h0, output_final_state=True,
                                      episode_start=es, chunk_size=16)
    for b in range(3):
        cuts = [0] + [t for t in range(1, 60) if es[b, t]] + [60]
        for i, (a, e) in enumerate(zip(cuts[:-1], cuts[1:])):
            init = h0[b:b + 1] if (i == 0 and not es[b, 0]) else None
            sl = lambda x: x[b:b + 1, a:e]  # noqa: E731
            o_ref, s_ref = fla_naive.naive_recurrent_gated_delta_rule(sl(q), sl(k), sl(v), sl(beta), sl(g),
                                                                      initial_state=init, output_final_state=True)
            assert rel(o[b:b + 1, a:e], o_ref) < 1e-5
        assert rel(s[b], s_ref[0]) < 1e-5


def test_gradients_chunk_vs_recurrence_fp64():
    q, k, v, g, beta, h0, es = make(B=2, T=37, H=2, K=5, V=4, seed=7, p_start=0.1)
    leaves = [x.clone().requires_grad_(True) for x in (q, k, v, g, beta, h0)]
    w_o = torch.randn(2, 37, 2, 4, dtype=torch.float64)
    w_s = torch.randn(2, 2, 5, 4, dtype=torch.float64)

    def grads(fn, **kw):
        o, s = fn(*leaves[:5], initial_state=leaves[5], output_final_state=True, episode_start=es, **kw)
        loss = (o * w_o).sum() + (s * w_s).sum()
        return torch.autograd.grad(loss, leaves)

    g_chunk = grads(ops.chunk_gated_delta_rule, chunk_size=16)
    g_rec = grads(ops.fused_recurrent_gated_delta_rule)
    for name, a, b in zip("q k v g beta h0".split(), g_chunk, g_rec):
        assert rel(a, b) < 1e-10, name


def test_gradcheck_small():
    q, k, v, g, beta, h0, es = make(B=1, T=9, H=1, K=3, V=2, seed=11, p_start=0.2)
    es[0, 4] = True

    def f(q, k, v, g, beta, h0):
        o, s = ops.chunk_gated_delta_rule(q, k, v, g, beta, initial_state=h0, output_final_state=True,
                                          episode_start=es, chunk_size=4)
        return o, s

    args = tuple(x.clone().requires_grad_(True) for x in (q, k, v, g, beta, h0))
    assert torch.autograd.gradcheck(f, args)


def test_cu_seqlens_equals_separate_sequences():
    q, k, v, g, beta, _, _ = make(B=1, T=50, dtype=torch.float64, seed=2)
    cu = torch.tensor([0, 7, 7, 30, 50])
    h0 = torch.randn(4, 2, 8, 6, dtype=torch.float64)
    o, s = ops.chunk_gated_delta_rule(q, k, v, g, beta, initial_state=h0, output_final_state=True,
                                      cu_seqlens=cu, chunk_size=16)
    o_r, s_r = ops.fused_recurrent_gated_delta_rule(q, k, v, g, beta, initial_state=h0, output_final_state=True,
                                                    cu_seqlens=cu)
    for n in range(4):
        a, e = int(cu[n]), int(cu[n + 1])
        sl = lambda x: x[:, a:e]  # noqa: E731
        if e > a:
            o_ref, s_ref = naive.naive_gated_delta_rule(sl(q), sl(k), sl(v), sl(g), sl(beta), initial_state=h0[n:n + 1])
            assert rel(o[:, a:e], o_ref) < 1e-10 and rel(o_r[:, a:e], o_ref) < 1e-10
        else:
            s_ref = h0[n:n + 1]  # an empty sequence keeps its initial state
        assert rel(s[n], s_ref[0]) < 1e-10 and rel(s_r[n], s_ref[0]) < 1e-10


def test_fla_packing_glue_is_exact():
    """The episode-start -> cu_seqlens packing used for fla on CUDA, checked on CPU with our varlen kernel in
    place of fla's (same calling convention: batch 1, cu_seqlens, one initial state per sequence)."""
    q, k, v, g, beta, h0, es = make(B=3, T=40, seed=9, p_start=0.12)
    for gated in (True, False):
        gg = g if gated else None
        o_ref, s_ref = ops.chunk_gated_delta_rule(q, k, v, gg, beta, initial_state=h0, output_final_state=True,
                                                  episode_start=es, chunk_size=16)
        o, s = fla_glue._run(ops.chunk_gated_delta_rule, q, k, v, gg, beta, None, h0, True, None, es)
        assert rel(o, o_ref) < 1e-10 and rel(s, s_ref) < 1e-10
        o, s = fla_glue._run(ops.fused_recurrent_gated_delta_rule, q, k, v, gg, beta, None, None, True, None, es)
        o_ref, s_ref = naive.naive_gated_delta_rule(q, k, v, gg, beta, episode_start=es)
        assert rel(o, o_ref) < 1e-10 and rel(s, s_ref) < 1e-10


def test_backend_recorded_on_cpu(cpu_kernel):
    q, k, v, g, beta, h0, es = make(B=1, T=3)
    ops.chunk_gated_delta_rule(q, k, v, g, beta)
    want = {"torch": "lanav-torch", "fused": "lanav-cpu-fused"}[cpu_kernel]
    assert ops.last_backend() == want and ops.last_op() == "chunk_gated_delta_rule"
    ops.fused_recurrent_gated_delta_rule(q, k, v, g, beta)
    assert ops.last_op() == "fused_recurrent_gated_delta_rule"


def _long(T, dtype, seed=1):
    q, k, v, g, beta, h0, es = make(B=2, T=T, H=2, K=32, V=32, dtype=torch.float32, seed=seed, p_start=0.002)
    q = F.normalize(q, dim=-1)
    g = g.clone()
    g[:, : T // 2] = 0.0  # a long stretch with no decay at all: the hardest case for the state magnitude
    return [x.to(dtype) for x in (q, k, v, g, beta)], es


def test_long_sequences_finite_and_bf16_close_to_fp32():
    (q, k, v, g, beta), es = _long(2000, torch.float32)
    o32, s32 = ops.chunk_gated_delta_rule(q, k, v, g, beta, output_final_state=True, episode_start=es)
    assert torch.isfinite(o32).all() and torch.isfinite(s32).all()
    ob, sb = ops.chunk_gated_delta_rule(*(x.to(torch.bfloat16) for x in (q, k, v, g, beta)), output_final_state=True,
                                        episode_start=es)
    assert ob.dtype == torch.bfloat16 and sb.dtype == torch.float32
    assert torch.isfinite(ob).all() and torch.isfinite(sb).all()
    assert rel(ob.float(), o32) < 2e-2 and rel(sb, s32) < 2e-2
    od, _ = ops.chunk_gated_delta_rule(q, k, v, None, beta, episode_start=es)  # DeltaNet, no decay
    assert torch.isfinite(od).all()


def test_bad_inputs_raise():
    q, k, v, g, beta, h0, es = make(B=2, T=6)
    with pytest.raises(ValueError, match="beta"):
        ops.chunk_gated_delta_rule(q, k, v, g, beta[:, :3])
    with pytest.raises(ValueError, match="k must"):
        ops.chunk_gated_delta_rule(q, k[..., :3], v, g, beta)
    with pytest.raises(ValueError, match="initial_state"):
        ops.chunk_gated_delta_rule(q, k, v, g, beta, initial_state=h0[:1])
    with pytest.raises(ValueError, match="episode_start"):
        ops.chunk_gated_delta_rule(q, k, v, g, beta, episode_start=es.float())
    with pytest.raises(ValueError, match="batch of 1"):
        ops.chunk_gated_delta_rule(q, k, v, g, beta, cu_seqlens=torch.tensor([0, 6]))
    with pytest.raises(ValueError, match="chunk_size"):
        ops.chunk_gated_delta_rule(q, k, v, g, beta, chunk_size=0)


def test_extreme_decays_stay_finite_and_exact_fp32():
    """Very strong decays (g down to -80 per token: exp(G) underflows inside a chunk) and no decay mixed."""
    q, k, v, g, beta, h0, es = make(B=2, T=150, dtype=torch.float32, seed=13)
    g = g.clone()
    g[:, 20:60] = -80.0
    g[:, 60:100] = 0.0
    o_ref, s_ref = ops.fused_recurrent_gated_delta_rule(q, k, v, g, beta, initial_state=h0, output_final_state=True,
                                                        episode_start=es)
    o, s = ops.chunk_gated_delta_rule(q, k, v, g, beta, initial_state=h0, output_final_state=True, episode_start=es)
    assert torch.isfinite(o).all() and torch.isfinite(s).all()
    assert rel(o, o_ref) < 1e-5 and rel(s, s_ref) < 1e-5


@pytest.mark.parametrize("T", [1, 2, 3, 5, 17])
def test_short_sequences(T):
    q, k, v, g, beta, h0, es = make(B=3, T=T, seed=T)
    o_ref, s_ref = naive.naive_gated_delta_rule(q, k, v, g, beta, initial_state=h0, episode_start=es)
    o, s = ops.chunk_gated_delta_rule(q, k, v, g, beta, initial_state=h0, output_final_state=True, episode_start=es)
    assert rel(o, o_ref) < 1e-10 and rel(s, s_ref) < 1e-10
    qp, kp = torch.nn.functional.elu(q) + 1, torch.nn.functional.elu(k) + 1
    o_ref, _ = naive.naive_linear_attn(qp, kp, v, episode_start=es)
    o, _ = ops.chunk_linear_attn(qp, kp, v, episode_start=es)
    assert rel(o, o_ref) < 1e-10


@pytest.mark.parametrize("gated", [True, False])
@pytest.mark.parametrize("group_elements", [1, 1 << 24])  # one chunk per group, and all chunks in one group
@pytest.mark.parametrize("K,V", [(6, 5), (32, 32)])  # small heads recompute P and K K^T; K V >= 4 C^2 keeps them
def test_memory_lean_backward_equals_plain_graph_fp64(gated, group_elements, K, V, monkeypatch):
    """The hand-written, recomputing backward (default) against autograd through every intermediate."""
    from lanav.ops.gated_delta_rule import chunk as gdr
    monkeypatch.setattr(gdr, "GROUP_ELEMENTS", group_elements)
    assert gdr._kept_names(16, K, V) == (("X", "P", "kk") if K * V >= 4 * 16 * 16 else ("X",))
    q, k, v, g, beta, h0, es = make(B=3, T=53, H=2, K=K, V=V, seed=21, p_start=0.1, gated=gated, strong=True)
    gen = torch.Generator().manual_seed(4)
    w_o = torch.randn(3, 53, 2, V, generator=gen, dtype=torch.float64)
    w_s = torch.randn(3, 2, K, V, generator=gen, dtype=torch.float64)
    names = "q k v g beta h0".split()

    def grads(lean, starts, with_state=True):
        leaves = [None if x is None else x.clone().requires_grad_(True) for x in (q, k, v, g, beta, h0)]
        o, s = ops.chunk_gated_delta_rule(*leaves[:5], initial_state=leaves[5], output_final_state=with_state,
                                          episode_start=starts, chunk_size=16, memory_lean=lean)
        loss = (o * w_o).sum() + ((s * w_s).sum() if with_state else 0.0)
        used = [x for x in leaves if x is not None]
        return o.detach(), torch.autograd.grad(loss, used)

    for starts in (es, None):
        for with_state in (True, False):
            o_l, g_l = grads(True, starts, with_state)
            o_p, g_p = grads(False, starts, with_state)
            assert torch.equal(o_l, o_p)
            for name, a, b in zip([n for n in names if not (n == "g" and not gated)], g_l, g_p):
                assert rel(a, b) < 1e-12, (name, starts is None, with_state)


def test_memory_lean_saves_less_than_plain_graph():
    """What autograd keeps alive after the forward: the lean path must hold a small fraction of the plain graph's
    bytes (inputs + one [B, H, K, V] state per chunk + the [C, C] UT inverses)."""
    q, k, v, g, beta, h0, _ = make(B=2, T=256, H=2, K=32, V=32, dtype=torch.float32, seed=2)

    def saved_bytes(lean):
        seen, total = set(), 0

        def pack(t):
            nonlocal total
            key = (t.untyped_storage().data_ptr(), t.dtype)
            if key not in seen:
                seen.add(key)
                total += t.untyped_storage().nbytes()
            return t

        leaves = [x.clone().requires_grad_(True) for x in (q, k, v, g, beta, h0)]
        with torch.autograd.graph.saved_tensors_hooks(pack, lambda t: t):
            o, s = ops.chunk_gated_delta_rule(*leaves[:5], initial_state=leaves[5], output_final_state=True,
                                              chunk_size=64, memory_lean=lean)
        return total

    lean, plain = saved_bytes(True), saved_bytes(False)
    assert lean < 0.35 * plain, (lean, plain)


@pytest.mark.parametrize("gated", [True, False])
@pytest.mark.parametrize("with_starts", [True, False])
def test_one_token_steps_equal_the_recurrence_fp64(gated, with_starts):
    """ops.gated_delta_step / ops.linear_attn_step token by token == the token recurrences, gradients included."""
    q, k, v, g, beta, h0, es = make(B=3, T=9, H=2, K=5, V=4, seed=17, p_start=0.25, gated=gated)
    es = es if with_starts else None
    leaves = [None if x is None else x.clone().requires_grad_(True) for x in (q, k, v, g, beta, h0)]
    used = [x for x in leaves if x is not None]
    o_ref, s_ref = ops.fused_recurrent_gated_delta_rule(*leaves[:5], initial_state=leaves[5], output_final_state=True,
                                                        episode_start=es)
    S, outs = leaves[5], []
    for t in range(9):
        o_t, S = ops.gated_delta_step(leaves[0][:, t], leaves[1][:, t], leaves[2][:, t],
                                      None if g is None else leaves[3][:, t], leaves[4][:, t], S,
                                      episode_start=None if es is None else es[:, t])
        outs.append(o_t)
    o = torch.stack(outs, 1)
    assert rel(o, o_ref) < 1e-12 and rel(S, s_ref) < 1e-12
    w = torch.randn_like(o)
    ga = torch.autograd.grad((o * w).sum() + S.sum(), used)
    gb = torch.autograd.grad((o_ref * w).sum() + s_ref.sum(), used)
    for a, b in zip(ga, gb):
        assert rel(a, b) < 1e-12
    qp, kp = F.elu(q) + 1, F.elu(k) + 1
    for normalize in (True, False):
        W = 4 + normalize
        s0 = torch.rand(3, 2, 5, W, dtype=torch.float64)
        o_ref, s_ref = ops.fused_recurrent_linear_attn(qp, kp, v, initial_state=s0, output_final_state=True,
                                                       episode_start=es, normalize=normalize)
        S, outs = s0, []
        for t in range(9):
            o_t, S = ops.linear_attn_step(qp[:, t], kp[:, t], v[:, t], S, normalize=normalize,
                                          episode_start=None if es is None else es[:, t])
            outs.append(o_t)
        assert rel(torch.stack(outs, 1), o_ref) < 1e-12 and rel(S, s_ref) < 1e-12
    with pytest.raises(ValueError, match="state"):
        ops.gated_delta_step(q[:, 0], k[:, 0], v[:, 0], None, beta[:, 0], h0[:1])


def test_chunked_kernel_under_bf16_autocast_computes_in_fp32():
    """Autocast must not reach inside the kernel (its matmuls would run in bf16 and clash with the lean
    forward's fp32 buffers): under autocast it gives the fp32 result, gradients included."""
    torch.manual_seed(0)
    B, T, H, K, V = 2, 70, 2, 16, 8
    q, k, v = torch.randn(B, T, H, K), F.normalize(torch.randn(B, T, H, K), dim=-1), torch.randn(B, T, H, V)
    g, beta = -torch.rand(B, T, H) * 0.1, torch.rand(B, T, H)
    leaves = [x.requires_grad_() for x in (q, k, v, g, beta)]
    o_ref, _ = ops.chunk_gated_delta_rule(*leaves)
    grads_ref = torch.autograd.grad(o_ref.square().sum(), leaves)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        o, _ = ops.chunk_gated_delta_rule(*leaves)
    assert o.dtype == torch.float32
    torch.testing.assert_close(o, o_ref)
    for a, b in zip(torch.autograd.grad(o.square().sum(), leaves), grads_ref):
        torch.testing.assert_close(a, b)
