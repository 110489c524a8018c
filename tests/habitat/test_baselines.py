"""habitat-baselines integration (lanav.habitat.baselines): the registered NetPolicy over any LANav backbone,
the rollout-start-state storages, and habitat-baselines' own ``ppo`` and ``ver`` trainers running 3 updates
with WSLA and with the Transformer on the embedded simulator registered in habitat.

habitat-lab and habitat-baselines are real; ``habitat_sim`` / ``magnum`` / ``corrade`` / ``torchvision``
are the test-only stand-ins of ``tests/habitat/habitat_stubs``. The trainers run in a subprocess
(``python -m lanav.habitat.baselines.run``) with the stand-ins' folder on PYTHONPATH and
``--preload habitat_stubs.autoinstall``, so habitat's worker processes (VER's env workers are forkserver
processes) import them too; the PPO runs use habitat's threaded vector env (``HABITAT_ENV_DEBUG=1``).
Skipped where habitat-lab or habitat-baselines is not installed.
"""

import math
import os
import re
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from tests.habitat.support import make_dataset, require_habitat

habitat = require_habitat(baselines=True)
pytestmark = pytest.mark.habitat

from gym import spaces  # noqa: E402
from habitat_baselines.common.rollout_storage import RolloutStorage  # noqa: E402

from lanav.backbones.state import State  # noqa: E402
from lanav.config import load_config  # noqa: E402
from lanav.habitat.baselines.policy import LANavNetPolicy  # noqa: E402
from lanav.habitat.baselines.state_layout import StateLayout  # noqa: E402
from lanav.habitat.baselines.storage import STATE_KEY, LANavRolloutStorage, LANavVERRolloutStorage  # noqa: E402
from lanav.policy import LANavPolicy  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
CONFIG = REPO / "configs" / "habitat" / "baselines_embedded.yaml"
STUBS = Path(__file__).parent
BACKBONES = ("wsla", "transformer")


def _policy(backbone: str, seed: int = 0) -> LANavNetPolicy:
    torch.manual_seed(seed)
    return LANavNetPolicy(LANavPolicy(load_config("tiny", [f"model.backbone={backbone}"]).model), spaces.Discrete(6))


def _obs_space(p: LANavNetPolicy) -> spaces.Dict:
    return spaces.Dict({"rgb": spaces.Box(0, 255, (16, 16, 3), np.uint8),
                        "clip_objectgoal": spaces.Box(-np.inf, np.inf, (p.lanav.text_dim,), np.float32)})


def _obs(g: torch.Generator, n: int, dim: int) -> dict:
    return {"rgb": torch.randint(0, 256, (n, 16, 16, 3), generator=g, dtype=torch.uint8),
            "clip_objectgoal": torch.randn(n, dim, generator=g)}


@pytest.mark.parametrize("backbone", BACKBONES)
def test_state_layout_round_trips_and_refuses_what_float32_cannot_hold(backbone):
    p = _policy(backbone)
    lay = p.layout
    st = p.lanav.initial_state(3)
    g = torch.Generator().manual_seed(1)
    st = State(st.kind, {k: (torch.randn(v.shape, generator=g) if v.is_floating_point()
                             else torch.randint(0, 1000, v.shape, generator=g)) for k, v in st.tensors.items()})
    h = lay.encode(st)
    assert h.shape == (3, 1, lay.size) and h.dtype == torch.float32 and lay.size == p.recurrent_hidden_size
    back = lay.decode(h)
    assert back.kind == st.kind
    for k, v in st.tensors.items():
        assert back.tensors[k].dtype == v.dtype and torch.equal(back.tensors[k], v), k
    with pytest.raises(ValueError, match=r"\[B, 1, "):
        lay.decode(h[:, :, :-1])
    other = _policy("transformer" if backbone == "wsla" else "wsla").lanav.initial_state(3)
    with pytest.raises(ValueError, match="does not fit"):
        lay.encode(other)
    if backbone == "transformer":
        big = State(st.kind, dict(st.tensors))
        name = next(k for k, v in st.tensors.items() if not v.is_floating_point())
        big.tensors[name] = torch.full_like(st.tensors[name], 2 ** 24)
        with pytest.raises(ValueError, match="float32 cannot hold"):
            lay.encode(big)


def _fill(storage, p: LANavNetPolicy, T: int, N: int, g: torch.Generator) -> None:
    """One rollout the way habitat-baselines' PPOTrainer writes it, with random frames, goals and episode ends."""
    dim = p.lanav.text_dim
    for t in range(T):
        step = storage.get_current_step(slice(0, N), 0)
        ad = p.act(step["observations"], step[STATE_KEY], step["prev_actions"], step["masks"])
        storage.insert(next_recurrent_hidden_states=ad.rnn_hidden_states, actions=ad.actions,
                       action_log_probs=ad.action_log_probs, value_preds=ad.values)
        masks = torch.rand(N, 1, generator=g) > 0.25          # ~1 in 4 steps ends an episode
        storage.insert(next_observations=_obs(g, N, dim), rewards=torch.randn(N, 1, generator=g), next_masks=masks)
        storage.advance_rollout()


@pytest.mark.parametrize("backbone", BACKBONES)
def test_storage_keeps_only_the_rollout_start_state_and_the_update_is_exact(backbone):
    """Two rollouts (the second starts from a carried, non-zero state, mid-episode); habitat-baselines'
    minibatches by env from LANavRolloutStorage re-run through LANavNetPolicy.evaluate_actions give the
    acting log-probs and values (PPO's ratio is 1 before the first step)."""
    T, N = 8, 4
    p = _policy(backbone)
    p.eval()
    g = torch.Generator().manual_seed(2)
    storage = LANavRolloutStorage(T, N, _obs_space(p), spaces.Discrete(6), p)
    assert STATE_KEY not in storage.buffers
    assert storage.state_bytes == 2 * N * p.layout.bytes_per_env
    every_step = RolloutStorage(T, N, _obs_space(p), spaces.Discrete(6), p).buffers[STATE_KEY]
    assert every_step.numel() * 4 == (T + 1) * N * p.layout.bytes_per_env    # what habitat's storage holds
    storage.insert_first_observations(_obs(g, N, p.lanav.text_dim))
    _fill(storage, p, T, N, g)
    storage.compute_returns(torch.zeros(N, 1), True, 0.99, 0.95)
    storage.after_update()
    assert storage.state_start.abs().sum() > 0 and torch.equal(storage.state_start, storage.state_now)
    _fill(storage, p, T, N, g)
    storage.compute_returns(torch.zeros(N, 1), True, 0.99, 0.95)
    advantages = storage.buffers["returns"] - storage.buffers["value_preds"]
    seen = 0
    for batch in storage.data_generator(advantages, 2):
        n = batch[STATE_KEY].shape[0]
        assert batch["action_log_probs"].shape == (T * n, 1)
        values, log_probs, entropy, _, aux = p.evaluate_actions(
            batch["observations"], batch[STATE_KEY], batch["prev_actions"], batch["masks"], batch["actions"],
            batch["rnn_build_seq_info"])
        assert log_probs.shape == values.shape == entropy.shape == (T * n, 1) and aux == {}
        torch.testing.assert_close(log_probs, batch["action_log_probs"], atol=2e-5, rtol=0)
        torch.testing.assert_close(values, batch["value_preds"], atol=2e-5, rtol=0)
        log_probs.sum().backward()                             # differentiable through the backbone
        seen += n
    assert seen == N
    assert any(q.grad is not None and q.grad.abs().sum() > 0 for q in p.lanav.backbone.parameters())


def test_ver_storage_holds_no_state_per_step():
    T, N = 8, 3
    p = _policy("wsla")
    s = LANavVERRolloutStorage(T, N, _obs_space(p), spaces.Discrete(6), p, variable_experience=False)
    slot = s.buffers[STATE_KEY]
    assert slot.shape == (T + 1, N, 1, p.layout.size) and slot.stride(0) == 0
    assert slot.untyped_storage().nbytes() == N * p.layout.bytes_per_env
    assert s.state_start.shape == s.next_hidden_states.shape == (N, 1, p.layout.size)
    assert s.state_bytes == 3 * N * p.layout.bytes_per_env
    with pytest.raises(ValueError, match="variable_experience=false"):
        LANavVERRolloutStorage(T, N, _obs_space(p), spaces.Discrete(6), p, variable_experience=True)


def test_policy_refuses_a_goal_embedding_of_another_size():
    p = _policy("wsla")
    obs = {"rgb": torch.zeros(2, 16, 16, 3, dtype=torch.uint8), "clip_objectgoal": torch.zeros(2, p.lanav.text_dim + 1)}
    with pytest.raises(ValueError, match="goal embeddings must have shape"):
        p.act(obs, torch.zeros(2, 1, p.layout.size), torch.zeros(2, 1, dtype=torch.long), torch.zeros(2, 1, dtype=torch.bool))


def test_from_config_freezes_the_presets_ppo_frozen_modules():
    """habitat-baselines' PPO optimises (and clips) the parameters that require grad: the modules the
    lanav preset's ppo.frozen_modules names must not be among them, as in LANav's own PPO."""
    from omegaconf import OmegaConf

    from lanav.habitat.baselines.policy import lanav_config

    conf = OmegaConf.create({"lanav": {"preset": "tiny", "backbone": "wsla", "overrides": []}})
    frozen = lanav_config(conf).ppo.frozen_modules
    assert set(frozen) == {"prev_action_embed", "image_encoder"}          # the tiny preset's
    p0 = _policy("wsla")
    p = LANavNetPolicy.from_config(conf, _obs_space(p0), spaces.Discrete(6))
    frozen_ids = {id(q) for name in frozen for q in getattr(p.lanav, name).parameters()}
    assert frozen_ids                                                      # both modules have parameters
    trainable = list(p.policy_parameters())
    assert trainable and not {id(q) for q in trainable} & frozen_ids
    assert {id(q) for q in trainable} == {id(q) for q in p.lanav.parameters() if id(q) not in frozen_ids}
    assert all(not q.requires_grad for name in frozen for q in getattr(p.lanav, name).parameters())
    # a preset without them keeps every parameter trainable; a name that is no module is refused by name
    conf2 = OmegaConf.create({"lanav": {"preset": "tiny", "overrides": ["ppo.frozen_modules=[]"]}})
    p2 = LANavNetPolicy.from_config(conf2, _obs_space(p0), spaces.Discrete(6))
    assert len(list(p2.policy_parameters())) == len(list(p2.lanav.parameters()))
    with pytest.raises(ValueError, match="ppo.frozen_modules names 'no_such_module'"):
        LANavNetPolicy(LANavPolicy(load_config("tiny").model), spaces.Discrete(6), frozen_modules=["no_such_module"])


# ---------------------------------------------------------------------------------- habitat-baselines' trainers
@pytest.fixture(scope="module")
def root(tmp_path_factory):
    return make_dataset(tmp_path_factory.mktemp("hab_baselines") / "ds")


def _train(root: Path, out: Path, trainer: str, backbone: str) -> str:
    storage = "LANavVERRolloutStorage" if trainer == "ver" else "LANavRolloutStorage"
    cmd = [sys.executable, "-m", "lanav.habitat.baselines.run", str(CONFIG),
           f"habitat.dataset.data_path='{root}/{{split}}/{{split}}.json.gz'", f"habitat.dataset.scenes_dir={root}/scenes",
           f"habitat.task.lab_sensors.clip_objectgoal_sensor.cache={out}/goal_cache.pkl",
           f"habitat_baselines.checkpoint_folder={out}/ckpt", f"habitat_baselines.tensorboard_dir={out}/tb",
           f"habitat_baselines.log_file={out}/train.log", f"habitat_baselines.trainer_name={trainer}",
           f"habitat_baselines.rollout_storage_name={storage}", f"lanav.backbone={backbone}",
           "--preload", "habitat_stubs.autoinstall"]
    env = dict(os.environ, OMP_NUM_THREADS="1",
               PYTHONPATH=os.pathsep.join([str(STUBS), str(REPO / "src"), os.environ.get("PYTHONPATH", "")]))
    if trainer == "ppo":
        env["HABITAT_ENV_DEBUG"] = "1"         # habitat's threaded vector env
    out.mkdir(parents=True, exist_ok=True)
    proc = subprocess.Popen(cmd, cwd=out, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True)
    try:
        text, _ = proc.communicate(timeout=420)
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)            # the run's session: VER's workers, if any outlived it
        except ProcessLookupError:
            pass
    assert proc.returncode == 0, text[-4000:]
    return text


@pytest.mark.parametrize("trainer", ["ppo", "ver"])
@pytest.mark.parametrize("backbone", BACKBONES)
def test_habitat_baselines_trainer_runs_3_updates(root, tmp_path, trainer, backbone):
    text = _train(root, tmp_path / "run", trainer, backbone)
    updates = re.findall(rf"^lanav: {trainer} update (\d+): action_loss (\S+)  value_loss (\S+)  dist_entropy (\S+)",
                         text, flags=re.M)
    assert [int(u[0]) for u in updates] == [1, 2, 3], text[-3000:]
    for _, *losses in updates:
        assert all(math.isfinite(float(x)) for x in losses)
    m = re.search(rf"^habitat-baselines {trainer}: 3 updates, (\d+) env steps", text, flags=re.M)
    assert m, text[-2000:]
    if trainer == "ppo":
        assert int(m.group(1)) == 3 * 2 * 8                   # 3 rollouts of 2 envs x T = 8
    else:
        assert int(m.group(1)) > 0                            # VER's report worker counts what its workers finished
    assert (tmp_path / "run" / "goal_cache.pkl").exists()     # written from the model's own text encoder
