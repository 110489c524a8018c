"""The renderer's per-pixel object output, labelled frames, and the aligned image tower (file, checks, policy path)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from lanav.encoders.aligned import (DEFAULT_FILE, AlignedImageEncoder, AlignedImageTower, TowerFileError, load_tower,
                                    save_tower)
from lanav.sim.render import Renderer
from lanav.sim.types import FLOOR, OBJECT, Home, ObjectInstance, SimConfig


def _box_home(obj_rgb=(0.9, 0.1, 0.1), elevation=0.0):
    """A 4 m x 4 m room with walls and one 0.6 m object cube ahead of (2, 3.2) looking along -z."""
    n, c = 40, 0.1
    cells = np.full((n, n), FLOOR, np.uint8)
    cells[0, :] = cells[-1, :] = cells[:, 0] = cells[:, -1] = 1
    heights = np.where(cells == 1, 2.5, 0.0).astype(np.float32)
    bottoms = np.zeros((n, n), np.float32)
    material = np.zeros((n, n), np.int16)
    material[cells == 1] = 1
    obj = np.full((n, n), -1, np.int32)
    sl = (slice(10, 16), slice(17, 23))            # z 1.0-1.6, x 1.7-2.3
    cells[sl] = OBJECT
    heights[sl] = elevation + 0.6
    bottoms[sl] = elevation
    material[sl] = 2
    obj[sl] = 0
    palette = np.array([[0.5, 0.5, 0.5], [0.7, 0.7, 0.6], obj_rgb], np.float32)
    return Home("box", "default", 0, c, cells, heights, bottoms, material, palette, np.zeros(3, np.uint8), obj,
                cells == FLOOR, 0.18, objects=[ObjectInstance("box_0", "chair", (2.0, 1.3), (0.6, 0.6), 0.6,
                                                              elevation, 0)])


def _aligned_tiny(path, *extra):
    """The tiny preset with the aligned tower file ``path`` (hash texts of MiniLM's size) and ``extra`` overrides."""
    from lanav.config import load_config

    return load_config("tiny", ["model.image_encoder=aligned", f"model.aligned_path={path}", "model.text_encoder=hash",
                                "model.text_dim=384", "model.cnn.goal_film=false", *extra])


@pytest.mark.parametrize("tilt", [0.0, math.radians(30.0), -math.radians(30.0)])
@pytest.mark.parametrize("elevation", [0.0, 0.7])
def test_render_labels_mark_exactly_the_object_pixels(tilt, elevation):
    """The object is the only red thing in the room: its label mask equals the red pixels (up to edge pixels)."""
    home = _box_home(elevation=elevation)
    r = Renderer(SimConfig(width=48, height=48, hfov=79.0, depth=True))
    h = r.atlas.index(home)
    rgb, depth, obj = r.render_labels(np.array([h]), np.array([2.0]), np.array([3.2]), np.array([0.1]),
                                      np.array([tilt]))
    red = (rgb[0, ..., 0].astype(int) > 2 * rgb[0, ..., 1].astype(int) + 20)
    lab = obj[0] >= 0
    assert lab.sum() > 20, "the object should be in view"
    assert set(np.unique(obj[0])) <= {-1, 0}
    assert (red ^ lab).sum() <= 0.05 * lab.sum(), f"{(red ^ lab).sum()} of {lab.sum()} pixels disagree"


def test_render_labels_needs_depth():
    with pytest.raises(ValueError, match="depth"):
        Renderer(SimConfig(width=8, height=8)).render_labels(np.zeros(1, np.int64), np.ones(1), np.ones(1),
                                                             np.zeros(1), np.zeros(1))


def test_pixel_counts_and_visibility():
    from lanav.sim.frames import LabelledFrames

    cat = np.full((2, 8, 8), -1, np.int8)
    cat[0, :4, :4] = 3          # 16 px of category 3 in the top-left quarter
    cat[1, 7, 7] = 5            # one pixel
    fr = LabelledFrames(np.zeros((2, 8, 8, 3), np.uint8), cat)
    cnt = fr.pixel_counts(2)
    assert cnt[0, 0, 0, 3] == 16 and cnt[0].sum() == 16 and cnt[1, 1, 1, 5] == 1
    vis = fr.visible(8)
    assert vis[0, 3] and not vis[1, 5] and vis.sum() == 1
    with pytest.raises(ValueError, match="grid"):
        fr.pixel_counts(3)


def test_sigmoid_loss_matches_definition():
    from lanav.align.build import sigmoid_loss

    torch.manual_seed(0)
    logits = torch.randn(4, 5, dtype=torch.float64)
    y = torch.tensor([[1, -1, 0, -1, 1]] * 4)
    want = 0.0
    for i in range(4):
        for j in range(5):
            if y[i, j] != 0:
                want += -math.log(1 / (1 + math.exp(-float(y[i, j]) * float(logits[i, j]))))
    assert torch.allclose(sigmoid_loss(logits, y), torch.tensor(want / 4, dtype=torch.float64))


def test_tower_file_roundtrip_and_corruption(tmp_path):
    torch.manual_seed(0)
    t = AlignedImageTower(width=8, hidden=16)
    p = tmp_path / "t.safetensors"
    save_tower(t, p, {"note": "test"})
    t2, prov = load_tower(p)
    assert prov == {"note": "test"}
    x = torch.randint(0, 256, (2, 32, 32, 3), dtype=torch.uint8)
    assert torch.equal(t.cells(x), t2.cells(x))
    # flip one byte of the tensor data: a clear error, never a silent load
    raw = bytearray(p.read_bytes())
    raw[-3] ^= 0xFF
    bad = tmp_path / "bad.safetensors"
    bad.write_bytes(bytes(raw))
    with pytest.raises(TowerFileError, match="corrupt"):
        load_tower(bad)
    (tmp_path / "junk.safetensors").write_bytes(b"not a file")
    with pytest.raises(TowerFileError, match="readable"):
        load_tower(tmp_path / "junk.safetensors")
    with pytest.raises(TowerFileError, match="not found"):
        load_tower(tmp_path / "missing.safetensors")
    with pytest.raises(ValueError, match="32, 32"):
        t.cells(torch.zeros(1, 16, 16, 3, dtype=torch.uint8))


def test_aligned_encoder_features_are_the_goal_logits():
    torch.manual_seed(0)
    t = AlignedImageTower(width=8, hidden=16).eval()
    enc = AlignedImageEncoder(t)
    x = torch.randint(0, 256, (3, 32, 32, 3), dtype=torch.uint8)
    g = torch.nn.functional.normalize(torch.randn(3, 384), dim=-1)
    f = enc(x, g)
    assert f.shape == (3, enc.out_dim) == (3, 16 + 1 + 16)
    logits = torch.stack([t.logits(x[i:i + 1], g[i:i + 1])[0, :, 0] for i in range(3)])
    assert torch.allclose(f[:, :16], logits.clamp(-8, 8) / 4, atol=1e-5)
    assert torch.allclose(f[:, 16], f[:, :16].max(-1).values)
    with pytest.raises(ValueError, match="goal embedding"):
        enc(x, None)


def test_policy_stores_frozen_aligned_features_and_never_trains_the_tower(tmp_path):
    """image_encoder=aligned: the rollout stores features (not frames), no tower parameter is trained."""
    from lanav.policy import LANavPolicy

    torch.manual_seed(0)
    path = tmp_path / "t.safetensors"
    save_tower(AlignedImageTower(width=8, hidden=16), path, {})
    cfg = _aligned_tiny(path, "model.aligned_features=pooled",
                               "model.aligned_cell_dim=0")
    pol = LANavPolicy(cfg.model)
    assert not any("tower" in k for k in pol.state_dict())
    obs = {"rgb": np.random.default_rng(0).integers(0, 256, (2, 32, 32, 3), dtype=np.uint8),
           "goal": np.array(["chair", "sofa"]), "prev_action": np.array([-1, 1])}
    inp = pol.encode_obs(obs)
    assert inp.image.shape == (2, 16 + 1 + 16) and inp.image.dtype == torch.float32
    out = pol.act(inp)
    seq = inp.map(lambda t: t[:, None])
    ev = pol.evaluate_actions(seq, out.action[:, None])
    ev.log_probs.sum().backward()
    tower = pol._image.tower
    assert all(p.grad is None for p in tower.parameters())


@pytest.mark.skipif(not DEFAULT_FILE.is_file(), reason="no shipped tower file")
def test_shipped_tower_matches_renderer_homes_and_vocabulary():
    """Fails when the renderer, the home generator or the vocabulary changed since the shipped tower was
    built: rebuild it with `lanav encoders build-image` (and commit the new file)."""
    from lanav.align.cli import check_tower

    problems = check_tower(None)
    assert problems == [], "\n".join(problems)


def test_fingerprint_detects_a_changed_look():
    from lanav.align.fingerprint import compare_fingerprints

    base = {"spec": {}, "vocab_hash": "a", "frames": 1, "appearance": {"chair": 1},
            "block_rgb": "AAAA", "category_pixels": "AAAAAA=="}
    assert compare_fingerprints(base, dict(base)) == []
    assert compare_fingerprints(base, dict(base, vocab_hash="b"))
    assert compare_fingerprints(base, dict(base, appearance={"chair": 2}))
    import base64

    shifted = base64.b64encode(bytes([200, 0, 0])).decode()
    assert any("look different" in p for p in compare_fingerprints(base, dict(base, block_rgb=shifted)))


def test_batch_targets_equal_frame_targets_and_text_subset_keeps_positives():
    from lanav.align.build import text_subset
    from lanav.align.labels import batch_targets, frame_targets
    from lanav.sim.frames import LabelledFrames

    rng = np.random.default_rng(0)
    cat = rng.integers(-1, 9, (6, 32, 32)).astype(np.int16)
    cat[cat > 3] = -1
    cat[0, :8, :8] = 7                         # a whole cell of label 7
    fr = LabelledFrames(np.zeros((6, 32, 32, 3), np.uint8), cat)
    fy, cy = frame_targets(fr, 4, 10)
    by, bc = batch_targets(torch.as_tensor(cat), 4, 10)
    assert np.array_equal(fy, by.numpy()) and np.array_equal(cy, bc.numpy())
    assert cy[0, 0, 7] == 1 and fy[0, 7] == 1
    # texts: 3 category texts (labels 0..2) + words labelled 3..9; words present in the batch are kept
    text_cat = np.arange(10)
    ti = text_subset(by, text_cat, 3, 2, torch.Generator().manual_seed(0))
    present = set(np.flatnonzero((fy[:, 3:] != -1).any(0)) + 3)
    assert set(range(3)) <= set(ti.tolist()) and present <= set(ti.tolist())
    assert len(ti) == 3 + len(present) + min(2, 7 - len(present))


def test_seeking_oracle_turns_left_until_the_goal_is_in_sight_then_is_the_oracle():
    from lanav.sim.agent import AgentState
    from lanav.sim.experts import OracleExpert, SeekingOracle
    from lanav.sim.types import TURN_LEFT, Episode, Goal, ViewPoint

    home = _box_home()
    vp = ViewPoint((2.0, 0.0, 2.2), (0.0, 0.0, 0.0, 1.0))
    ep = Episode("0", "box", (2.0, 0.0, 3.2), (0.0, 0.0, 0.0, 1.0), "chair", [Goal("chair", "box_0", (2.0, 0.3, 1.3), [vp])],
                 1.0, 1.0)
    s = SeekingOracle(home, ep)
    facing = AgentState(2.0, 3.2, 0.0)               # heading 0 looks along -z: at the object
    behind = AgentState(2.0, 3.2, math.pi)
    assert s.goal_in_sight(facing) and not s.goal_in_sight(behind)
    assert s.act(behind) == TURN_LEFT
    assert s.act(facing) == OracleExpert(home, ep).act(facing)
    # after a full turn without a sighting it follows the oracle
    s2 = SeekingOracle(home, ep)
    s2.goal_in_sight = lambda state: False
    acts = [s2.act(behind) for _ in range(SeekingOracle.SEEK_TURNS + 1)]
    assert acts[:-1] == [TURN_LEFT] * SeekingOracle.SEEK_TURNS
    assert acts[-1] == OracleExpert(home, ep).act(behind)


def test_labelled_home_frames_label_the_objects_with_the_given_labels():
    from lanav.sim.frames import labelled_home_frames

    fr = labelled_home_frames([_box_home()], [np.array([5])], 16, SimConfig(width=32, height=32), seed=0)
    assert fr.rgb.shape == (16, 32, 32, 3) and fr.category.dtype == np.int16
    assert set(np.unique(fr.category)) <= {-1, 5} and (fr.category == 5).any()
    with pytest.raises(ValueError, match="one label array per home"):
        labelled_home_frames([_box_home()], [], 4, SimConfig(width=32, height=32))


def test_aligned_grid_features_keep_every_cell():
    """features="grid": the same logits and max, then the hidden grid cell by cell (its mean is "pooled")."""
    torch.manual_seed(0)
    t = AlignedImageTower(width=8, hidden=16).eval()
    pooled, grid = AlignedImageEncoder(t), AlignedImageEncoder(t, "grid")
    x = torch.randint(0, 256, (3, 32, 32, 3), dtype=torch.uint8)
    g = torch.nn.functional.normalize(torch.randn(3, 384), dim=-1)
    fp, fg = pooled(x, g), grid(x, g)
    assert grid.cell_grid == (16, 16) and pooled.cell_grid is None
    assert fg.shape == (3, grid.out_dim) == (3, 16 + 1 + 16 * 16)
    assert torch.equal(fg[:, :17], fp[:, :17])
    cells = fg[:, 17:].reshape(3, 16, 16)
    assert torch.allclose(cells, t.hidden_grid(x))
    assert torch.allclose(cells.mean(1), fp[:, 17:], atol=1e-6)
    with pytest.raises(ValueError, match="pooled.*grid"):
        AlignedImageEncoder(t, "cells")


def _grid_policy(tmp_path, cell_dim):
    from lanav.policy import LANavPolicy

    path = tmp_path / "t.safetensors"
    save_tower(AlignedImageTower(width=8, hidden=16), path, {})
    cfg = _aligned_tiny(path, "model.aligned_features=grid",
                               f"model.aligned_cell_dim={cell_dim}")
    return cfg, LANavPolicy(cfg.model)


@pytest.mark.parametrize("cell_dim", [0, 4])
def test_policy_with_grid_features_stores_them_and_projects_cells(tmp_path, cell_dim):
    """The rollout stores the grid features computed at acting time; the update reads the stored features
    (it never runs the tower: a tower that raises in the update does not break it); the per-cell projection
    is trained, the tower never; act step by step equals evaluate_actions over the sequence."""
    torch.manual_seed(0)
    cfg, pol = _grid_policy(tmp_path, cell_dim)
    assert not any("tower" in k for k in pol.state_dict())
    assert ("cell_proj.weight" in pol.state_dict()) == bool(cell_dim)
    fused = 17 + 16 * (cell_dim or 16) + 384 + cfg.model.prev_action_dim
    assert pol.fuse.in_features == fused
    rng = np.random.default_rng(0)
    steps, state, actions = [], pol.initial_state(2), []
    logps = []
    for t in range(3):
        obs = {"rgb": rng.integers(0, 256, (2, 32, 32, 3), dtype=np.uint8), "goal": np.array(["chair", "sofa"]),
               "prev_action": np.array([-1, 1]) if t == 0 else actions[-1].numpy()}
        out = pol.act(obs, state)
        assert out.inputs.image.shape == (2, 17 + 16 * 16) and out.inputs.image.dtype == torch.float32
        state = out.state
        steps.append(out.inputs)
        actions.append(out.action)
        logps.append(out.log_prob)
    seq = type(steps[0]).stack(steps)
    tower = pol._image.tower
    tower.hidden_grid = None   # the update must not need the tower
    ev = pol.evaluate_actions(seq, torch.stack(actions, 1))
    assert torch.allclose(ev.log_probs, torch.stack(logps, 1), atol=1e-5)
    ev.log_probs.sum().backward()
    assert all(p.grad is None for p in tower.parameters())
    if cell_dim:
        assert pol.cell_proj.weight.grad is not None and pol.cell_proj.weight.grad.abs().sum() > 0


def test_cell_projection_needs_grid_features(tmp_path):
    from lanav.config import load_config
    from lanav.policy import LANavPolicy

    path = tmp_path / "t.safetensors"
    save_tower(AlignedImageTower(width=8, hidden=16), path, {})
    cfg = _aligned_tiny(path, "model.aligned_cell_dim=4",
                               "model.aligned_features=pooled")
    with pytest.raises(ValueError, match="aligned_features=grid"):
        LANavPolicy(cfg.model)
    # another encoder ignores the aligned encoder's option (as the aligned one ignores model.cnn)
    cnn = load_config("tiny", ["model.aligned_cell_dim=4"])
    assert cnn.model.image_encoder == "cnn" and not hasattr(LANavPolicy(cnn.model), "cell_proj")


def test_pooled_checkpoint_into_a_grid_policy_fails_clearly(tmp_path):
    """A checkpoint of the pooled-feature policy loaded into a grid policy: a clear shape error, not garbage."""
    from lanav.eval.checkpoint import CheckpointError, load_checkpoint, load_weights, save_checkpoint
    from lanav.policy import LANavPolicy

    path = tmp_path / "t.safetensors"
    save_tower(AlignedImageTower(width=8, hidden=16), path, {})
    base = ["model.aligned_features=pooled", "model.aligned_cell_dim=0"]
    old = LANavPolicy(_aligned_tiny(path, *base).model)
    save_checkpoint(tmp_path / "ck", model=old, counters={}, config=_aligned_tiny(path, *base))
    new = LANavPolicy(_aligned_tiny(path, *base, "model.aligned_features=grid", "model.aligned_cell_dim=4").model)
    with pytest.raises((CheckpointError, ValueError), match="fuse"):
        load_weights(new, load_checkpoint(tmp_path / "ck"))


def test_checkpoint_from_before_the_grid_option_loads_as_pooled(tmp_path):
    """A checkpoint whose saved config predates model.aligned_features / aligned_cell_dim (the keys absent)
    is rebuilt with the pooled features it was trained on, and its weights load."""
    from lanav.config import to_dict
    from lanav.eval.checkpoint import save_checkpoint
    from lanav.eval.loading import load_policy
    from lanav.policy import LANavPolicy

    path = tmp_path / "t.safetensors"
    save_tower(AlignedImageTower(width=8, hidden=16), path, {})
    cfg = _aligned_tiny(path, "model.aligned_features=pooled",
                               "model.aligned_cell_dim=0")
    old = LANavPolicy(cfg.model)
    saved = to_dict(cfg)
    del saved["model"]["aligned_features"], saved["model"]["aligned_cell_dim"]
    save_checkpoint(tmp_path / "ck", model=old, counters={}, config=saved)
    loaded = load_policy(tmp_path / "ck")
    assert loaded.config.model.aligned_features == "pooled" and loaded.policy.image_dim == 16 + 1 + 16
    for k, v in old.state_dict().items():
        assert torch.equal(v, loaded.policy.state_dict()[k])


@pytest.mark.parametrize("size", [32, 16])
def test_channels_last_tower_equals_the_reference_form_with_gradients(size):
    """hidden_grid (patch matmuls, folded input scaling, channels-last 3x3 conv) = hidden_grid_reference (the
    architecture as written), float64, for uint8 and float frames, and so are the parameters' gradients."""
    torch.manual_seed(1)
    t = AlignedImageTower(width=8, hidden=12, size=size).double()
    for p in t.parameters():                      # non-trivial biases too
        p.data.normal_(0.0, 0.3)
    x8 = torch.randint(0, 256, (3, size, size, 3), dtype=torch.uint8)
    xf = x8.double() / 255.0                      # the reference's own uint8 path rounds x / 255 in float32
    torch.testing.assert_close(t.hidden_grid(x8), t.hidden_grid_reference(xf), atol=1e-12, rtol=0)
    xf = torch.rand(3, size, size, 3, dtype=torch.float64)
    w = torch.randn(3, (size // 8) ** 2, 12, dtype=torch.float64)
    grads = []
    for form in (t.hidden_grid, t.hidden_grid_reference):
        t.zero_grad()
        out = form(xf)
        (out * w).sum().backward()
        grads.append((out.detach(), {k: p.grad.clone() for k, p in t.named_parameters() if p.grad is not None}))
    (a, ga), (b, gb) = grads
    torch.testing.assert_close(a, b, atol=1e-12, rtol=0)
    assert sorted(ga) == sorted(gb) and len(ga) == 8              # the four convolutions' weights and biases
    for k in ga:
        torch.testing.assert_close(ga[k], gb[k], atol=1e-10, rtol=0, msg=k)
    with pytest.raises(ValueError, match="uint8.*floating point"):
        t.hidden_grid(x8.int())
    with pytest.raises(ValueError, match=f"rgb \\[B, {size}, {size}, 3\\]"):
        t.hidden_grid(x8[:, :8])
