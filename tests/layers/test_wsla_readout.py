"""WSLA's weighted readout against the paper's formula, with non-trivial lambda.

[paper] WSLA section: u_t^(h) = sum_e exp(lambda_e) / sum_j exp(lambda_j) o_t^(h,e), lambda in R^E shared
by heads and time. At lambda's zero initialisation every weighting that sums to one over equal
logits looks the same, and forward-vs-step tests cannot see a formula both forms share. Here lambda
is random, and the whole mixer output is recomputed from the raw parameters in float64: per-head
SiLU projections, expansion (q~^(h,e) = W_exp_q[h, e] q^(h)), L2 norm, Gated DeltaNet gates, one
gated delta rule per sub-head written as a loop, the softmax-weighted sum written out with exp,
per-head RMSNorm, SiLU output gate, W_o. Both the training form (``forward``) and the acting form
(``step``) must equal it, and so must the gradient with respect to lambda.
"""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F

import lanav.layers.wsla as wsla
from lanav.layers.primitives import split_heads
from lanav.layers.wsla import WSLAMixer, _orthogonal_blocks

D, H, E, B, T = 12, 2, 3, 2, 9
DK = D // H


def make_mixer(seed: int, norm: str = "head") -> WSLAMixer:
    torch.manual_seed(seed)
    m = WSLAMixer(D, H, expand=E, weighting="learned", norm=norm, chunk_size=4).double()
    with torch.no_grad():
        m.readout_logits.copy_(torch.tensor([1.3, -0.7, 0.4], dtype=torch.float64))
        m.o_norm.weight.copy_(1.0 + 0.3 * torch.randn_like(m.o_norm.weight))
    return m


def reference(m: WSLAMixer, x: torch.Tensor, start: torch.Tensor) -> torch.Tensor:
    """The mixer's output from the paper's equations, written out (no code of the package used)."""
    qkv = m.qkv
    lam = m.readout_logits
    w = torch.exp(lam) / torch.exp(lam).sum()                          # softmax(lambda), by hand
    y = torch.zeros(B, T, D, dtype=torch.float64)
    for b in range(B):
        S = torch.zeros(H, E, DK, DK, dtype=torch.float64)
        for t in range(T):
            z = x[b, t]
            if start[b, t]:
                S = torch.zeros_like(S)
            q = F.silu(F.linear(z, qkv.q_proj.weight, qkv.q_proj.bias)).view(H, DK)
            k = F.silu(F.linear(z, qkv.k_proj.weight, qkv.k_proj.bias)).view(H, DK)
            v = F.linear(z, qkv.v_proj.weight, qkv.v_proj.bias).view(H, DK)
            a = F.linear(z, m.gates.a_proj.weight, m.gates.a_proj.bias).view(H, E)
            beta = torch.sigmoid(F.linear(z, m.gates.b_proj.weight, m.gates.b_proj.bias)).view(H, E)
            decay = torch.exp(-torch.exp(m.gates.A_log.view(H, E)) * F.softplus(a + m.gates.dt_bias.view(H, E)))
            heads = []
            for h in range(H):
                u = torch.zeros(DK, dtype=torch.float64)
                for e in range(E):
                    qe = m.W_exp_q[h, e] @ q[h]
                    ke = m.W_exp_k[h, e] @ k[h]
                    qe, ke = (t / torch.sqrt((t ** 2).sum() + 1e-6) for t in (qe, ke))   # fla's l2norm
                    Se = decay[h, e] * S[h, e]
                    Se = Se + beta[h, e] * torch.outer(ke, v[h] - Se.T @ ke)
                    S[h, e] = Se
                    o = Se.T @ (qe * DK ** -0.5)                         # sub-head readout o^(h,e)
                    u = u + w[e] * o                                     # u^(h) = sum_e softmax(lambda)_e o^(h,e)
                heads.append(u)
            U = torch.stack(heads)                                       # [H, dv]
            if m.norm == "head":
                U = U / torch.sqrt((U ** 2).mean(-1, keepdim=True) + m.o_norm.eps) * m.o_norm.weight
                U = U.flatten()
            else:
                U = U.flatten()
                U = U / torch.sqrt((U ** 2).mean() + m.o_norm.eps) * m.o_norm.weight
            gate = F.silu(F.linear(z, m.g_proj.weight))
            y[b, t] = F.linear(U * gate, m.o_proj.weight)
    return y


def inputs(seed: int):
    g = torch.Generator().manual_seed(seed)
    x = torch.randn(B, T, D, generator=g, dtype=torch.float64)
    start = torch.zeros(B, T, dtype=torch.bool)
    start[0, 5] = True
    start[1, 0] = True
    return x, start


@pytest.mark.parametrize("norm", ["head", "model"])
def test_forward_equals_the_papers_readout(norm):
    m = make_mixer(0, norm)
    x, start = inputs(1)
    y, _ = m(x, m.init_state(B, x.device, x.dtype), start)
    torch.testing.assert_close(y, reference(m, x, start), rtol=1e-9, atol=1e-10)


@pytest.mark.parametrize("norm", ["head", "model"])
def test_step_equals_the_papers_readout(norm):
    m = make_mixer(2, norm)
    x, start = inputs(3)
    state = m.init_state(B, x.device, x.dtype)
    ys = []
    for t in range(T):
        y, state = m.step(x[:, t], state, start[:, t])
        ys.append(y)
    torch.testing.assert_close(torch.stack(ys, 1), reference(m, x, start), rtol=1e-9, atol=1e-10)


def test_lambda_gradient_equals_the_papers():
    m = make_mixer(4)
    x, start = inputs(5)
    c = torch.randn(B, T, D, generator=torch.Generator().manual_seed(6), dtype=torch.float64)
    y, _ = m(x, m.init_state(B, x.device, x.dtype), start)
    (g_ours,) = torch.autograd.grad((y * c).sum(), m.readout_logits)
    (g_ref,) = torch.autograd.grad((reference(m, x, start) * c).sum(), m.readout_logits)
    torch.testing.assert_close(g_ours, g_ref, rtol=1e-8, atol=1e-10)
    assert g_ref.abs().min() > 1e-6          # lambda matters


def test_readout_weights_are_softmax_of_lambda():
    m = make_mixer(7)
    lam = m.readout_logits.detach()
    torch.testing.assert_close(m.readout_weights(), torch.exp(lam) / torch.exp(lam).sum())
    u = WSLAMixer(D, H, expand=E, weighting="uniform")
    assert "readout_logits" not in dict(u.named_parameters())
    torch.testing.assert_close(u.readout_weights(), torch.full((E,), 1.0 / E))


def test_step_without_grad_reuses_the_fused_weights_and_equals_the_paper():
    """The acting path (no autograd): fused input weights and expansion cached on the mixer, same numbers."""
    m = make_mixer(8)
    x, start = inputs(9)
    ref = reference(m, x, start)
    state = m.init_state(B, x.device, x.dtype)
    with torch.no_grad():
        for t in range(T):
            y, state = m.step(x[:, t], state, start[:, t])
            torch.testing.assert_close(y, ref[:, t], rtol=1e-9, atol=1e-10)
    assert "_step_in" in m.__dict__ and "_step_exp" in m.__dict__


def test_bf16_step_keeps_gates_in_the_work_dtype(monkeypatch):
    """A bf16 mixer acts in bf16 but hands the kernel float32 gates and state, and answers in bf16."""
    seen = {}
    real = wsla.gated_delta_step

    def spy(q, k, v, g, beta, state, **kw):
        seen.update(g=g.dtype, beta=beta.dtype, state=state.dtype)
        return real(q, k, v, g, beta, state, **kw)

    monkeypatch.setattr(wsla, "gated_delta_step", spy)
    m = make_mixer(10).float()
    mb = make_mixer(10).to(torch.bfloat16)
    x, start = inputs(11)
    with torch.no_grad():
        y, _ = mb.step(x[:, 0].to(torch.bfloat16), mb.init_state(B, x.device, torch.bfloat16), start[:, 0])
        assert seen == {"g": torch.float32, "beta": torch.float32, "state": torch.float32}
        y32, _ = m.step(x[:, 0].float(), m.init_state(B, x.device, torch.float32), start[:, 0])
    assert y.dtype == torch.bfloat16
    torch.testing.assert_close(y.float(), y32, rtol=5e-2, atol=5e-2)


def test_training_form_recomputes_the_expansion_instead_of_keeping_it(monkeypatch):
    """With E > 1 (E = 2 too) the [B, T, H, E, dk] expansion is checkpointed from CHECKPOINT_MIN_ELEMENTS on:
    autograd keeps less of it; below that size it is kept (recomputing costs more than it saves)."""
    kept = []

    def pack(t):
        kept.append(t.numel())
        return t

    for E_ in (2, 3):
        m = WSLAMixer(D, H, expand=E_).double()
        z = torch.randn(B, T, D, dtype=torch.float64, requires_grad=True)
        qkv = (m.qkv.q_proj(z), m.qkv.k_proj(z), m.qkv.v_proj(z))
        kept.clear()
        with torch.autograd.graph.saved_tensors_hooks(pack, lambda t: t):
            m._expand_qk(*(split_heads(x, H) for x in qkv[:2]))
        plain = sum(kept)
        kept.clear()
        with torch.autograd.graph.saved_tensors_hooks(pack, lambda t: t):
            m._features(z, qkv)
        small = sum(kept)                      # this test's sizes are far below the threshold: kept
        assert small >= plain, E_
        monkeypatch.setattr(wsla, "CHECKPOINT_MIN_ELEMENTS", 1)
        kept.clear()
        with torch.autograd.graph.saved_tensors_hooks(pack, lambda t: t):
            q, k, *_ = m._features(z, qkv)
        gates_only = sum(kept)
        monkeypatch.undo()
        assert gates_only < plain, E_
        assert q.shape == (B, T, H * E_, DK)


def test_expansion_blocks_are_the_sign_fixed_q_of_a_gaussian():
    """W_exp's init: Q of the QR of a Gaussian with R's diagonal made positive (the unique such Q: Haar)."""
    torch.manual_seed(12)
    blocks = _orthogonal_blocks(5, 4).double()
    torch.manual_seed(12)
    gauss = torch.randn(5, 4, 4).double()
    eye = torch.eye(4, dtype=torch.float64).expand(5, 4, 4)
    torch.testing.assert_close(blocks.transpose(-1, -2) @ blocks, eye, atol=1e-6, rtol=0)
    r = blocks.transpose(-1, -2) @ gauss                   # = R of gauss = blocks R
    torch.testing.assert_close(r, r.triu(), atol=1e-5, rtol=0)
    assert (torch.diagonal(r, dim1=-2, dim2=-1) > 0).all()


def test_constructor_defaults_options_and_errors():
    m = WSLAMixer(8, 2)
    assert (m.layer_idx, m.expand, m.weighting, m.norm, m.chunk_size) == (0, 4, "learned", "head", None)
    assert m.o_norm.eps == 1e-5 and WSLAMixer(8, 2, norm_eps=1e-3).o_norm.eps == 1e-3
    c = WSLAMixer(8, 2, expand=2, use_short_conv=True, conv_size=2)
    assert [conv.kernel_size for conv in c.qkv.convs] == [2, 2, 2]
    st = c.init_state(3, torch.device("cpu"), torch.float64)
    assert set(st) == {"S", "conv_q", "conv_k", "conv_v"} and all(x.dtype == torch.float64 for x in st.values())
    assert st["S"].shape == (3, 4, 4, 4)
    for kw, msg in ((dict(expand=0), "expand must be a positive int, got 0"),
                    (dict(expand=2.0), "expand must be a positive int, got 2.0"),
                    (dict(weighting="max"), "weighting must be one of ('learned', 'uniform'), got 'max'"),
                    (dict(norm="batch"), "norm must be one of ('head', 'model'), got 'batch'")):
        with pytest.raises(ValueError) as err:
            WSLAMixer(8, 2, **kw)
        assert str(err.value) == msg
