"""The kernels' entry points: argument checks (whole messages: what was expected and what was given),
defaults (scale, final state only when asked), the work dtype of results, the backend record, packed
sequences with per-sequence initial states, and the one-token steps, against hand-made inputs and the
naive oracles (which are checked here against values computed by hand on a two-token example)."""

from __future__ import annotations

import inspect

import pytest
import torch
import torch.nn.functional as F

from lanav import ops
from lanav.ops import backend
from lanav.ops.checks import check_gate, check_qkv, check_state
from lanav.ops.gated_delta_rule.inputs import validate
from lanav.ops.linear_attn.state import EPS, readout
from lanav.ops.naive import naive_gated_delta_rule, naive_linear_attn
from tests._numerics import rel

D64 = torch.float64


def rnd(*shape, seed=0, dtype=D64):
    return torch.randn(*shape, generator=torch.Generator().manual_seed(seed), dtype=D64).to(dtype)


def message(fn, *args, **kw) -> str:
    with pytest.raises(ValueError) as err:
        fn(*args, **kw)
    return str(err.value)


# ----------------------------------------------------------------------------- checks
def test_check_qkv_messages_and_sizes():
    q = torch.zeros(2, 3, 4, 5)
    assert check_qkv(q, q, torch.zeros(2, 3, 4, 7)) == (2, 3, 4, 5, 7)
    assert message(check_qkv, [1.0], q, q) == "q must be a 4-D tensor [B, T, H, D], got list"
    assert message(check_qkv, q, q[0], q) == "k must be a 4-D tensor [B, T, H, D], got (3, 4, 5)"
    assert message(check_qkv, q, q, q.long()) == "v must be floating point, got torch.int64"
    assert message(check_qkv, q, torch.zeros(2, 3, 4, 6), q) == "k must have the shape of q (2, 3, 4, 5), got (2, 3, 4, 6)"
    assert message(check_qkv, q, q, torch.zeros(2, 3, 5, 5)) == ("v must have shape [B, T, H, V] = [2, 3, 4, V], got "
                                                                 "(2, 3, 5, 5)")
    assert message(check_qkv, q, q, torch.zeros(2, 2, 4, 5)) == ("v must have shape [B, T, H, V] = [2, 3, 4, V], got "
                                                                 "(2, 2, 4, 5)")
    assert message(check_qkv, q, q, torch.zeros(1, 3, 4, 5)).startswith("v must have shape")
    e = torch.zeros(2, 0, 4, 5)
    assert message(check_qkv, e, e, e) == "sequences must have at least one token (T >= 1)"


def test_check_gate_and_state_messages():
    assert check_gate(None, "g", 2, 3, 4, optional=True) is None
    assert check_gate(torch.zeros(2, 3, 4), "g", 2, 3, 4, optional=False) is None
    assert message(check_gate, None, "beta", 2, 3, 4, optional=False) == "beta is required: a tensor [B, T, H] = [2, 3, 4]"
    assert message(check_gate, torch.zeros(2, 3), "g", 2, 3, 4, optional=True) == ("g must have shape [B, T, H] = "
                                                                                   "[2, 3, 4], got (2, 3)")
    assert message(check_gate, 0.5, "g", 2, 3, 4, optional=True) == "g must have shape [B, T, H] = [2, 3, 4], got float"
    assert check_state(None, (1, 2)) is None and check_state(torch.zeros(1, 2), (1, 2)) is None
    assert message(check_state, torch.zeros(1, 3), (1, 2)) == "initial_state must have shape [1, 2], got (1, 3)"
    assert message(check_state, [0.0], (1, 2), "state") == "state must have shape [1, 2], got list"


def test_validate_packed_and_batched_arguments():
    q = torch.zeros(1, 6, 2, 3)
    v = torch.zeros(1, 6, 2, 4)
    beta = torch.ones(1, 6, 2)
    cu = torch.tensor([0, 2, 6], dtype=torch.int32)
    B, T, H, K, V, c, es = validate(q, q, v, None, beta, torch.zeros(2, 2, 3, 4), None, cu)
    assert (B, T, H, K, V, es) == (1, 6, 2, 3, 4, None) and c.dtype == torch.long and c.tolist() == [0, 2, 6]
    assert message(validate, q, q, v, None, beta, torch.zeros(1, 2, 3, 4), None, cu) == (
        "initial_state must have shape [2, 2, 3, 4], got (1, 2, 3, 4)")
    assert message(validate, q, q, v, None, beta, None, torch.zeros(1, 6, dtype=torch.bool), cu) == (
        "pass either cu_seqlens (packed sequences) or episode_start, not both")
    assert message(validate, q, q, v, torch.zeros(1, 6), beta, None, None, None).startswith("g must have shape")
    assert message(validate, q, q, v, None, None, None, None, None).startswith("beta is required")
    start = torch.zeros(1, 6, dtype=torch.bool)
    *_, c, es = validate(q, q, v, None, beta, None, start, None)
    assert c is None and es is start
    assert message(validate, q, q, v, None, beta, torch.zeros(2, 2, 3, 4), None, None) == (
        "initial_state must have shape [1, 2, 3, 4], got (2, 2, 3, 4)")


# ----------------------------------------------------------------------------- the oracles by hand
def test_naive_gated_delta_rule_by_hand():
    """Two tokens, one head, K = V = 1 (scalars): S1 = b1 v1 k1 (S0 = 0), o1 = S1 q1 s;
    S2 = e^g2 S1 + b2 k2 (v2 - e^g2 S1 k2), o2 = S2 q2 s; a start at t = 2 zeroes S1 first."""
    k, q, v = [0.5, 2.0], [1.5, -1.0], [3.0, 4.0]
    g, b, s = [-0.1, -0.7], [0.8, 0.4], 0.6
    t = lambda x: torch.tensor(x, dtype=D64).view(1, 2, 1, 1)  # noqa: E731
    S1 = b[0] * k[0] * v[0]
    S2a = torch.exp(torch.tensor(g[1], dtype=D64)).item() * S1
    S2 = S2a + b[1] * k[1] * (v[1] - S2a * k[1])
    o, S = naive_gated_delta_rule(t(q), t(k), t(v), t(g).view(1, 2, 1), t(b).view(1, 2, 1), scale=s)
    assert o.flatten().tolist() == pytest.approx([S1 * q[0] * s, S2 * q[1] * s], rel=1e-14)
    assert S.item() == pytest.approx(S2, rel=1e-14)
    # initial state, and a start at t = 2 (S <- 0 before the decay)
    o, S = naive_gated_delta_rule(t(q), t(k), t(v), t(g).view(1, 2, 1), t(b).view(1, 2, 1), scale=s,
                                  initial_state=torch.full((1, 1, 1, 1), 2.0, dtype=D64),
                                  episode_start=torch.tensor([[False, True]]))
    e1 = torch.exp(torch.tensor(g[0], dtype=D64)).item() * 2.0
    S1i = e1 + b[0] * k[0] * (v[0] - e1 * k[0])
    assert o.flatten().tolist() == pytest.approx([S1i * q[0] * s, b[1] * k[1] * v[1] * q[1] * s], rel=1e-14)
    # no decay (DeltaNet) and the default scale K ** -0.5 = 1
    o, _ = naive_gated_delta_rule(t(q), t(k), t(v), None, t(b).view(1, 2, 1))
    S2n = S1 + b[1] * k[1] * (v[1] - S1 * k[1])
    assert o.flatten().tolist() == pytest.approx([S1 * q[0], S2n * q[1]], rel=1e-14)


def test_naive_linear_attn_by_hand():
    """K = 2, V = 1: A_t = sum k v, r_t = sum k, o_t = A^T q / max(q . r, 1e-6)."""
    q = torch.tensor([[1.0, 2.0], [0.5, 0.25]], dtype=D64).view(1, 2, 1, 2)
    k = torch.tensor([[0.3, 0.7], [1.1, 0.2]], dtype=D64).view(1, 2, 1, 2)
    v = torch.tensor([2.0, -1.0], dtype=D64).view(1, 2, 1, 1)
    T = lambda *x: torch.tensor(x, dtype=D64)  # noqa: E731
    A1, r1 = T(0.6, 1.4), T(0.3, 0.7)
    A2, r2 = A1 + T(-1.1, -0.2), r1 + T(1.1, 0.2)
    q1, q2 = T(1.0, 2.0), T(0.5, 0.25)
    o, S = naive_linear_attn(q, k, v)
    want = [float(A1 @ q1 / (q1 @ r1)), float(A2 @ q2 / (q2 @ r2))]
    assert o.flatten().tolist() == pytest.approx(want, rel=1e-14)
    assert S.shape == (1, 1, 2, 2) and S[0, 0, :, 0].tolist() == pytest.approx(A2.tolist())
    assert S[0, 0, :, 1].tolist() == pytest.approx(r2.tolist())
    o, S = naive_linear_attn(q, k, v, scale=3.0, normalize=False)
    assert o.flatten().tolist() == pytest.approx([float(A1 @ q1) * 3, float(A2 @ q2) * 3], rel=1e-14)
    assert S.shape == (1, 1, 2, 1)
    h0 = torch.tensor([[0.5, 9.0], [0.25, 8.0]], dtype=D64).view(1, 1, 2, 2)
    o, _ = naive_linear_attn(q, k, v, initial_state=h0, episode_start=torch.tensor([[False, True]]))
    A1h, r1h = A1 + T(0.5, 0.25), r1 + T(9.0, 8.0)
    want = [float(A1h @ q1 / (q1 @ r1h)), float(T(-1.1, -0.2) @ q2 / (q2 @ T(1.1, 0.2)))]
    assert o.flatten().tolist() == pytest.approx(want, rel=1e-14)
    o, _ = naive_linear_attn(q, k, v, initial_state=h0[..., :1], normalize=False)
    assert o[0, 0, 0, 0].item() == pytest.approx(float((A1 + T(0.5, 0.25)) @ q1), rel=1e-14)
    # the 1e-6 floor of the normaliser
    o, _ = naive_linear_attn(q * 1e-9, k, v)
    assert o[0, 0, 0, 0].item() == pytest.approx(float(A1 @ q1) * 1e-9 / 1e-6, rel=1e-12)


def test_linear_attn_readout_floor():
    nd = torch.tensor([[2.0, 4.0], [3.0, 1e-9], [1.0, -2.0]], dtype=D64)
    assert EPS == 1e-6
    assert readout(nd, 1, True).flatten().tolist() == pytest.approx([0.5, 3.0 / 1e-6, 1.0 / 1e-6])
    assert torch.equal(readout(nd, 1, False), nd)


# ----------------------------------------------------------------------------- gated delta rule entry points
def gdr_inputs(B=2, T=7, H=2, K=4, V=3, dtype=D64, seed=0):
    q, k, v = rnd(B, T, H, K, seed=seed), F.normalize(rnd(B, T, H, K, seed=seed + 1), dim=-1), rnd(B, T, H, V, seed=seed + 2)
    g = F.logsigmoid(rnd(B, T, H, seed=seed + 3)) / 3
    beta = torch.sigmoid(rnd(B, T, H, seed=seed + 4))
    h0 = rnd(B, H, K, V, seed=seed + 5) * 0.5
    return [x.to(dtype) for x in (q, k, v, g, beta, h0)]


FORMS = [ops.chunk_gated_delta_rule, ops.fused_recurrent_gated_delta_rule]


@pytest.mark.parametrize("form", FORMS)
def test_gdr_defaults_final_state_scale_and_record(form):
    q, k, v, g, beta, h0 = gdr_inputs()
    es = torch.zeros(2, 7, dtype=torch.bool)
    es[0, 3] = True
    o_ref, s_ref = naive_gated_delta_rule(q, k, v, g, beta, initial_state=h0, episode_start=es)
    o, s = form(q, k, v, g, beta, initial_state=h0, output_final_state=True, episode_start=es)
    assert rel(o, o_ref) < 1e-12 and rel(s, s_ref) < 1e-12
    # small heads on CPU: the chunked entry point runs the fused numba kernel ("auto" mode)
    want = backend.CPU_FUSED if form is ops.chunk_gated_delta_rule else backend.TORCH
    assert backend.last_backend() == want and backend.last_op() == form.__name__
    o2, s2 = form(q, k, v, g, beta, initial_state=h0, episode_start=es)
    assert s2 is None and torch.equal(o, o2)
    o3, _ = form(q, k, v, g, beta, scale=0.3, initial_state=h0, episode_start=es)
    assert rel(o3, naive_gated_delta_rule(q, k, v, g, beta, scale=0.3, initial_state=h0, episode_start=es)[0]) < 1e-12
    # no decay, no initial state, no starts
    o4, s4 = form(q, k, v, None, beta, output_final_state=True)
    o4r, s4r = naive_gated_delta_rule(q, k, v, None, beta)
    assert rel(o4, o4r) < 1e-12 and rel(s4, s4r) < 1e-12


@pytest.mark.parametrize("form", FORMS)
def test_gdr_dtypes(form):
    q, k, v, g, beta, h0 = gdr_inputs(dtype=torch.bfloat16)
    o, s = form(q, k, v, g, beta, initial_state=h0.float(), output_final_state=True)
    assert o.dtype == torch.bfloat16 and s.dtype == torch.float32
    o_ref, s_ref = naive_gated_delta_rule(q, k, v, g, beta, initial_state=h0.float())
    assert rel(o.float(), o_ref) < 2e-2 and rel(s, s_ref) < 1e-5


@pytest.mark.parametrize("form", FORMS)
def test_gdr_packed_sequences_with_initial_states(form):
    """cu_seqlens: each packed sequence runs from its own initial state, as if alone."""
    q, k, v, g, beta, _ = gdr_inputs(B=1, T=9)
    lens = [2, 0, 7]
    cu = torch.tensor([0, 2, 2, 9])
    h0 = rnd(3, 2, 4, 3, seed=9)
    o0, s0 = form(q, k, v, None, beta, initial_state=h0, output_final_state=True, cu_seqlens=cu)   # no decay
    o0r, s0r = naive_gated_delta_rule(q[:, 2:], k[:, 2:], v[:, 2:], None, beta[:, 2:], initial_state=h0[2:])
    assert rel(o0[:, 2:], o0r) < 1e-12 and rel(s0[2:], s0r) < 1e-12
    o, s = form(q, k, v, g, beta, initial_state=h0, output_final_state=True, cu_seqlens=cu)
    assert o.shape == (1, 9, 2, 3) and s.shape == (3, 2, 4, 3)
    a = 0
    for n, ln in enumerate(lens):
        sl = slice(a, a + ln)
        if ln:
            o_ref, s_ref = naive_gated_delta_rule(q[:, sl], k[:, sl], v[:, sl], g[:, sl], beta[:, sl],
                                                  initial_state=h0[n:n + 1])
            assert rel(o[:, sl], o_ref) < 1e-12 and rel(s[n:n + 1], s_ref) < 1e-12
        else:
            assert torch.equal(s[n], h0[n])
        a += ln


def test_chunk_size_is_checked_and_any_positive_size_is_exact():
    q, k, v, g, beta, h0 = gdr_inputs(T=11)
    for bad in (0, -16, 16.0, "64"):
        assert message(ops.chunk_gated_delta_rule, q, k, v, g, beta, chunk_size=bad) == (
            f"chunk_size must be a positive int or None, got {bad!r}")
        assert message(ops.chunk_linear_attn, q, k, v, chunk_size=bad) == f"chunk_size must be a positive int, got {bad!r}"
    o_ref, s_ref = naive_gated_delta_rule(q, k, v, g, beta, initial_state=h0)
    for C in (1, 3, 4, 5, 16, None):   # None: the size picked by head size
        o, s = ops.chunk_gated_delta_rule(q, k, v, g, beta, initial_state=h0, output_final_state=True, chunk_size=C)
        assert rel(o, o_ref) < 1e-12 and rel(s, s_ref) < 1e-12, C
    for T in (1, 2):
        o, s = ops.chunk_gated_delta_rule(q[:, :T], k[:, :T], v[:, :T], g[:, :T], beta[:, :T], initial_state=h0,
                                          output_final_state=True)
        o_r, s_r = naive_gated_delta_rule(q[:, :T], k[:, :T], v[:, :T], g[:, :T], beta[:, :T], initial_state=h0)
        assert rel(o, o_r) < 1e-12 and rel(s, s_r) < 1e-12


@pytest.mark.parametrize("gated", [True, False])
@pytest.mark.parametrize("grad", [True, False])
def test_gated_delta_step_equals_the_oracle_token_by_token(gated, grad):
    q, k, v, g, beta, h0 = gdr_inputs(T=4)
    g = g if gated else None
    es = torch.tensor([[False, True, False, False], [True, False, False, True]])
    o_ref, s_ref = naive_gated_delta_rule(q, k, v, g, beta, scale=0.7, initial_state=h0, episode_start=es)
    S = h0.clone()
    with torch.set_grad_enabled(grad):
        for t in range(4):
            o, S = ops.gated_delta_step(q[:, t], k[:, t], v[:, t], None if g is None else g[:, t], beta[:, t], S,
                                        scale=0.7, episode_start=es[:, t])
            assert o.dtype == D64 and rel(o, o_ref[:, t]) < 1e-12
    assert rel(S, s_ref) < 1e-12
    # the default scale is K ** -0.5, and no episode_start means no reset
    o, S1 = ops.gated_delta_step(q[:, 0], k[:, 0], v[:, 0], None if g is None else g[:, 0], beta[:, 0], h0)
    o_r, s_r = naive_gated_delta_rule(q[:, :1], k[:, :1], v[:, :1], None if g is None else g[:, :1], beta[:, :1],
                                      initial_state=h0)
    assert rel(o, o_r[:, 0]) < 1e-12 and rel(S1, s_r) < 1e-12
    assert torch.equal(h0, gdr_inputs(T=4)[5])      # the state passed in is not changed


def test_step_shape_errors_name_every_shape():
    q, k, v, g, beta, h0 = gdr_inputs(T=1)
    assert message(ops.gated_delta_step, q[:, 0], k[:, 0, :1], v[:, 0], g[:, 0], beta[:, 0], h0) == (
        "gated_delta_step: q, k [B, H, K], v [B, H, V], state [B, H, K, V] expected, got (2, 2, 4), (2, 1, 4), "
        "(2, 2, 3), (2, 2, 4, 3)")
    assert message(ops.gated_delta_step, q[:, 0], k[:, 0], v[:1, 0], g[:, 0], beta[:, 0], h0).startswith("gated_delta_step")
    assert message(ops.gated_delta_step, q[:, 0], k[:, 0], v[:, 0], g[:, 0], beta[:, 0], h0[..., :2]).startswith(
        "gated_delta_step")
    st = torch.zeros(2, 2, 4, 4, dtype=D64)
    assert message(ops.linear_attn_step, q[:, 0], k[:, 0], v[:, 0], st[..., :3]) == (
        "linear_attn_step: q, k [B, H, K], v [B, H, V], state [B, H, K, V + 1] expected, got (2, 2, 4), (2, 2, 4), "
        "(2, 2, 3), (2, 2, 4, 3)")
    assert message(ops.linear_attn_step, q[:, 0], k[:, 0], v[:, 0], st, normalize=False) == (
        "linear_attn_step: q, k [B, H, K], v [B, H, V], state [B, H, K, V] expected, got (2, 2, 4), (2, 2, 4), "
        "(2, 2, 3), (2, 2, 4, 4)")
    assert message(ops.linear_attn_step, q[:, 0], k[:, 0, :, :3], v[:, 0], st).startswith("linear_attn_step")
    assert message(ops.linear_attn_step, q[:, 0], k[:, 0], v[:1, 0], st).startswith("linear_attn_step")


# ----------------------------------------------------------------------------- linear attention entry points
def la_inputs(B=2, T=7, H=2, K=3, V=4, dtype=D64):
    q, k = F.elu(rnd(B, T, H, K, seed=1)) + 1, F.elu(rnd(B, T, H, K, seed=2)) + 1
    return [x.to(dtype) for x in (q, k, rnd(B, T, H, V, seed=3))]


LA_FORMS = [ops.chunk_linear_attn, ops.fused_recurrent_linear_attn]


@pytest.mark.parametrize("form", LA_FORMS)
@pytest.mark.parametrize("normalize", [True, False])
def test_linear_attn_forms_defaults_and_record(form, normalize):
    q, k, v = la_inputs()
    W = 5 if normalize else 4
    h0 = torch.rand(2, 2, 3, W, generator=torch.Generator().manual_seed(4), dtype=D64)
    es = torch.tensor([[False, False, True, False, False, False, False], [True] + [False] * 6])
    o_ref, s_ref = naive_linear_attn(q, k, v, scale=1.0, initial_state=h0, episode_start=es, normalize=normalize)
    o, s = form(q, k, v, initial_state=h0, output_final_state=True, episode_start=es, normalize=normalize)
    assert rel(o, o_ref) < 1e-12 and rel(s, s_ref) < 1e-12 and s.shape == (2, 2, 3, W)
    assert backend.last_backend() == "lanav-torch" and backend.last_op() == form.__name__
    o2, s2 = form(q, k, v, initial_state=h0, episode_start=es, normalize=normalize)
    assert s2 is None and torch.equal(o, o2)
    # scale multiplies q: visible without the normaliser (with it, only the 1e-6 floor moves)
    o3, _ = form(q, k, v, scale=2.5, normalize=normalize)
    assert rel(o3, naive_linear_attn(q, k, v, scale=2.5, normalize=normalize)[0]) < 1e-12
    ob, sb = form(*(x.to(torch.bfloat16) for x in (q, k, v)), output_final_state=True, normalize=normalize)
    assert ob.dtype == torch.bfloat16 and sb.dtype == torch.float32
    # a float64 initial state with float32 inputs: the state is kept in the work dtype (float32)
    o5, s5 = form(q.float(), k.float(), v.float(), initial_state=h0, output_final_state=True, normalize=normalize)
    assert o5.dtype == torch.float32 and s5.dtype == torch.float32


@pytest.mark.parametrize("normalize", [True, False])
def test_linear_attn_chunk_sizes(normalize):
    q, k, v = la_inputs(T=11)
    o_ref, s_ref = naive_linear_attn(q, k, v, normalize=normalize)
    for C in (1, 3, 4, 64):
        o, s = ops.chunk_linear_attn(q, k, v, output_final_state=True, normalize=normalize, chunk_size=C)
        assert rel(o, o_ref) < 1e-12 and rel(s, s_ref) < 1e-12, C


@pytest.mark.parametrize("normalize", [True, False])
def test_linear_attn_step_equals_the_oracle(normalize):
    q, k, v = la_inputs(T=4)
    W = 5 if normalize else 4
    h0 = torch.rand(2, 2, 3, W, generator=torch.Generator().manual_seed(4), dtype=D64)
    es = torch.tensor([[False, True, False, False], [True, False, False, True]])
    o_ref, s_ref = naive_linear_attn(q, k, v, scale=0.5, initial_state=h0, episode_start=es, normalize=normalize)
    S = h0
    for t in range(4):
        o, S = ops.linear_attn_step(q[:, t], k[:, t], v[:, t], S, scale=0.5, episode_start=es[:, t], normalize=normalize)
        assert rel(o, o_ref[:, t]) < 1e-12
    assert rel(S, s_ref) < 1e-12
    o, S = ops.linear_attn_step(q[:, 0], k[:, 0], v[:, 0], h0, normalize=normalize)
    o_r, s_r = naive_linear_attn(q[:, :1], k[:, :1], v[:, :1], initial_state=h0, normalize=normalize)
    assert rel(o, o_r[:, 0]) < 1e-12 and rel(S, s_r) < 1e-12


def test_steps_compute_in_the_state_dtype():
    """bf16 activations with a float32 state (the acting path under autocast): the step computes and returns in
    float32, close to the float64 oracle, and exactly what the same (bf16-representable) values give in float32."""
    q, k, v, g, beta, h0 = gdr_inputs(T=1)
    o_ref, s_ref = naive_gated_delta_rule(q, k, v, g, beta, scale=0.9, initial_state=h0)
    b16 = lambda x: x.to(torch.bfloat16)  # noqa: E731
    f32 = lambda x: b16(x).float()  # noqa: E731
    o, S = ops.gated_delta_step(b16(q[:, 0]), b16(k[:, 0]), b16(v[:, 0]), b16(g[:, 0]), b16(beta[:, 0]), h0.float(),
                                scale=0.9)
    assert o.dtype == torch.float32 and S.dtype == torch.float32
    assert rel(o.double(), o_ref[:, 0]) < 2e-2 and rel(S.double(), s_ref) < 2e-2
    o32, S32 = ops.gated_delta_step(f32(q[:, 0]), f32(k[:, 0]), f32(v[:, 0]), f32(g[:, 0]), f32(beta[:, 0]), h0.float(),
                                    scale=0.9)
    assert torch.equal(o, o32) and torch.equal(S, S32)
    ql, kl, vl = la_inputs(T=1)
    st = torch.rand(2, 2, 3, 5, generator=torch.Generator().manual_seed(4), dtype=D64)
    o_ref, s_ref = naive_linear_attn(ql, kl, vl, scale=0.5, initial_state=st)
    no_start = torch.tensor([False, False])
    o, S = ops.linear_attn_step(b16(ql[:, 0]), b16(kl[:, 0]), b16(vl[:, 0]), st.float(), scale=0.5,
                                episode_start=no_start)
    assert o.dtype == torch.float32 and S.dtype == torch.float32
    assert rel(o.double(), o_ref[:, 0]) < 2e-2 and rel(S.double(), s_ref) < 2e-2
    o32, S32 = ops.linear_attn_step(f32(ql[:, 0]), f32(kl[:, 0]), f32(vl[:, 0]), st.float(), scale=0.5,
                                    episode_start=no_start)
    assert torch.equal(o, o32) and torch.equal(S, S32)


def test_oracles_compute_in_float32_at_least():
    """bf16 inputs: the oracles give exactly what they give for the same values in float32."""
    q, k, v, g, beta, h0 = (x.to(torch.bfloat16) for x in gdr_inputs(T=5))
    f = lambda *xs: [x.float() for x in xs]  # noqa: E731
    es = torch.tensor([[False, False, True, False, False], [False] * 5])
    o, s = naive_gated_delta_rule(q, k, v, g, beta, scale=0.3, initial_state=h0, episode_start=es)
    o32, s32 = naive_gated_delta_rule(*f(q, k, v, g, beta), scale=0.3, initial_state=h0.float(), episode_start=es)
    assert o.dtype == s.dtype == torch.float32 and torch.equal(o, o32) and torch.equal(s, s32)
    ql, kl, vl = (x.to(torch.bfloat16) for x in la_inputs(T=5))
    st = torch.rand(2, 2, 3, 5, generator=torch.Generator().manual_seed(4)).to(torch.bfloat16)
    for normalize in (True, False):
        s0 = st if normalize else st[..., :4]
        o, s = naive_linear_attn(ql, kl, vl, scale=0.3, initial_state=s0, episode_start=es, normalize=normalize)
        o32, s32 = naive_linear_attn(*f(ql, kl, vl), scale=0.3, initial_state=s0.float(), episode_start=es,
                                     normalize=normalize)
        assert o.dtype == s.dtype == torch.float32 and torch.equal(o, o32) and torch.equal(s, s32)


def test_default_chunk_sizes_are_fla_s():
    """fla's chunk kernels default to chunk 64 and so do ours (the mixers pass None to the gated delta rule,
    which then picks by head size). Any size is exact (tested above), so only a pinned default shows a
    changed one."""
    assert inspect.signature(ops.chunk_linear_attn).parameters["chunk_size"].default == 64
    assert inspect.signature(ops.chunk_gated_delta_rule).parameters["chunk_size"].default == 64
