"""The training loop on the fake corridor env: smoke run, bit-exact resume, 2-process DD-PPO."""

from __future__ import annotations

import json
import os
import shutil
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
import torch.multiprocessing as mp

from lanav.config import load_config
from lanav.policy.lanav_policy import LANavPolicy
from lanav.eval import checkpoint as ckpt
from lanav.eval.validation import evaluate_on_env, make_actor
from tests.fakes.corridor import CorridorVectorEnv
from lanav.train.trainer import Trainer

HERE = Path(__file__).resolve().parent

OVERRIDES = ["rollout.num_envs=4", "model.context_length=6", "model.backbone=gru", "dagger.total_steps=96",
             "ppo.total_steps=96", "checkpoint.interval_steps=48", "eval.interval_steps=48", "eval.episodes=4",
             "ppo.critic_warmup_start=0", "ppo.critic_update_start=1", "ppo.actor_warmup_start=1",
             "ppo.actor_update_start=2", "logging.tensorboard=false", "logging.progress=false", "num_threads=1"]


def make_env(cfg, n, seed):
    return CorridorVectorEnv(n, length=5, max_steps=8, size=8, seed=seed)


def make_policy(cfg, device):
    return LANavPolicy(cfg.model)


def evaluate(kind, policy):
    return evaluate_on_env(make_actor(kind, policy), CorridorVectorEnv(4, length=5, max_steps=8, size=8, seed=7), 4)


def tiny_cfg(*extra):
    return load_config("tiny", OVERRIDES + list(extra))


def trainer(out, *extra, **kw):
    return Trainer(tiny_cfg(*extra), out_dir=out, make_env=make_env, make_policy=make_policy, evaluate=evaluate, **kw)


def weights(t: Trainer) -> dict[str, torch.Tensor]:
    return {k: v.detach().clone() for k, v in t.policy.state_dict().items()}


def test_smoke_train_writes_logs_and_checkpoints(tmp_path):
    t = trainer(tmp_path)
    before = weights(t)
    res = t.run()
    assert res["counters"]["stage"] == 2 and res["counters"]["env_steps"] == 192   # 4 envs x 6 steps x 8 updates
    after = weights(t)
    assert any(not torch.equal(before[k], after[k]) for k in before)
    lines = (tmp_path / "log.jsonl").read_text().splitlines()
    tags = {__import__("json").loads(l)["tag"] for l in lines}
    assert {"train_dagger", "train_ppo", "val"} <= tags
    assert (tmp_path / "checkpoints" / "latest.json").is_file() and (tmp_path / "checkpoints" / "best.json").is_file()
    ck = ckpt.load_checkpoint(tmp_path / "checkpoints", model=t.policy)
    assert ck.counters["env_steps"] == 192 and ck.config["model"]["backbone"] == "gru"
    final = t.final_evaluation()
    t.close()
    assert final["expert"]["sr"] == 1.0 and set(final) == {"policy", "random", "expert"}


def test_ppo_lr_follows_warmup_schedule(tmp_path):
    # OVON's shape: the critic starts at optim.lr (1e-3 here) and decays to ppo.lr by critic_update_start (1);
    # the actor is 0 until actor_warmup_start (1) and reaches ppo.lr at actor_update_start (2)
    t = trainer(tmp_path, "ppo.lr=1e-4", "ppo.linear_lr_decay=false")
    opt = t.make_optimizer("ppo")
    assert t.set_lr(opt, "ppo", 0, 10) == {"lr_actor": 0.0, "lr_critic": pytest.approx(1e-3)}
    lrs = t.set_lr(opt, "ppo", 1, 10)
    assert lrs["lr_critic"] == pytest.approx(1e-4) and lrs["lr_actor"] == 0.0
    assert t.set_lr(opt, "ppo", 5, 10)["lr_actor"] == pytest.approx(1e-4)
    critic_ids = {id(p) for p in t.policy.critic.parameters()}
    assert {id(p) for p in opt.param_groups[1]["params"]} == critic_ids
    t.close()


def test_resume_reproduces_uninterrupted_run_bit_for_bit(tmp_path):
    full = trainer(tmp_path / "full")
    full.run()
    full.close()
    # killed after 3 updates (mid-segment: segments are 2 updates), then resumed to the end; the stop
    # also crosses the DAgger -> PPO boundary on the resumed side
    part = trainer(tmp_path / "part", stop_after_updates=3)
    assert part.run()["stopped"]
    part.close()
    shutil.copytree(tmp_path / "part", tmp_path / "fresh")
    resumed = trainer(tmp_path / "part")
    resumed.run(resume=True)
    resumed.close()
    a, b = weights(full), weights(resumed)
    assert a.keys() == b.keys()
    for k in a:
        assert torch.equal(a[k], b[k]), f"weights differ after resume: {k}"
    # the real use: resumed in a new process, which has none of this one's state (numba's pool, caches)
    _in_fresh_process(f"t = trainer({str(tmp_path / 'fresh')!r}); t.run(resume=True); t.close(); "
                      f"torch.save(weights(t), {str(tmp_path / 'fresh.pt')!r})")
    c = torch.load(tmp_path / "fresh.pt")
    for k in a:
        assert torch.equal(a[k], c[k]), f"weights differ after resume in a fresh process: {k}"
    # a resumed run with another model refuses the checkpoint
    other = trainer(tmp_path / "part", "model.d_model=24")
    with pytest.raises(ckpt.CheckpointError):
        other.run(resume=True)
    other.close()


def test_resume_from_a_stage_end_with_a_larger_total_trains_on(tmp_path):
    """Training longer: a finished PPO stage (3 updates, its last segment cut at 1 of 2) resumed with twice the
    steps goes on from its last checkpoint (mid-segment: a segment starts there), reproducibly; resumed instead
    from the checkpoint before (a segment boundary), it equals one run with the larger total bit for bit."""
    short = trainer(tmp_path / "short", "stages=[ppo]", "ppo.total_steps=72", "checkpoint.keep_last=2")
    short.run()
    short.close()
    shutil.copytree(tmp_path / "short", tmp_path / "again")
    shutil.copytree(tmp_path / "short", tmp_path / "boundary")
    runs = []
    for name in ("short", "again"):
        t = trainer(tmp_path / name, "stages=[ppo]", "ppo.total_steps=144")
        res = t.run(resume=True)
        t.close()
        assert res["counters"]["update"] == 0 and res["counters"]["env_steps"] == 144   # 6 updates of 24 steps
        runs.append(weights(t))
    for k in runs[0]:
        assert torch.equal(runs[0][k], runs[1][k]), f"two resumes differ: {k}"
    long = trainer(tmp_path / "long", "stages=[ppo]", "ppo.total_steps=144")
    long.run()
    long.close()
    src = tmp_path / "boundary"
    dirs = sorted(p.name for p in (src / "checkpoints").iterdir() if p.is_dir())
    assert dirs == ["ckpt-000000000048", "ckpt-000000000072"]
    (src / "checkpoints" / "latest.json").write_text('{"dir": "ckpt-000000000048"}')   # the segment boundary
    t = trainer(src, "stages=[ppo]", "ppo.total_steps=144")
    t.run(resume=True)
    t.close()
    a, b = weights(long), weights(t)
    for k in a:
        assert torch.equal(a[k], b[k]), f"resumed at a segment boundary with the larger total differs: {k}"


def _in_fresh_process(code: str) -> str:
    """Run ``code`` in a new interpreter with this module's names imported; returns its stdout."""
    root = HERE.parents[1]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(root / "src"), str(root)]))
    r = subprocess.run([sys.executable, "-c", "import torch\nfrom tests.train.test_loop import *\n" + code],
                       cwd=root, env=env, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    return r.stdout


def test_trainer_keeps_the_configured_torch_threads_in_a_fresh_process(tmp_path):
    # the first numba.set_num_threads of a process launches numba's OpenMP pool, which (once torch has
    # used its OpenMP threads: the sum below, or pytest's conftest asking get_num_threads) reset the
    # thread count of the libgomp torch shares: the first trainer of a process ran with all cores
    # despite num_threads=1 (and unlike later ones, so a resume in the same process was not bit-exact)
    out = _in_fresh_process(f"torch.set_num_threads(1); torch.ones(1 << 17).sum(); "
                            f"t = trainer({str(tmp_path / 'a')!r}, 'num_threads=0'); print(torch.get_num_threads()); "
                            f"torch.set_num_threads(2); "
                            f"t = trainer({str(tmp_path / 'b')!r}, 'num_threads=1'); print(torch.get_num_threads())")
    assert out.split() == ["1", "1"]


def test_resume_without_checkpoint_is_a_clear_error(tmp_path):
    t = trainer(tmp_path / "empty")
    with pytest.raises(FileNotFoundError, match="latest.json"):
        t.run(resume=True)
    t.close()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _dist_worker(rank: int, world: int, port: int, out: str) -> None:
    sys.path.insert(0, str(HERE.parents[1]))   # the repo root: this module is tests.train.test_loop
    os.environ.update(MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port), RANK=str(rank), WORLD_SIZE=str(world),
                      LOCAL_RANK=str(rank))
    torch.set_num_threads(1)
    # 2 PPO updates: the actor frozen in the first (its parameters take no gradient on either rank), full in the second
    t = Trainer(tiny_cfg("checkpoint.interval_steps=0", "eval.interval_steps=0", "ppo.actor_warmup_start=1",
                         "ppo.actor_update_start=1"), out_dir=out,
                make_env=make_env, make_policy=make_policy, evaluate=evaluate)
    t.run()
    torch.save({"weights": t.policy.state_dict(), "actions": t.buffer.actions.clone(),
                "steps": t.counters.env_steps}, Path(out) / f"rank{rank}.pt")
    t.close()
    t.ctx.close()


def test_two_process_ddppo_keeps_weights_identical(tmp_path):
    port = _free_port()
    mp.start_processes(_dist_worker, args=(2, port, str(tmp_path)), nprocs=2, join=True, start_method="spawn")
    r0 = torch.load(tmp_path / "rank0.pt")
    r1 = torch.load(tmp_path / "rank1.pt")
    # each rank stepped its own envs (different seeds), yet the weights stayed identical
    assert not torch.equal(r0["actions"], r1["actions"])
    for k in r0["weights"]:
        assert torch.equal(r0["weights"][k], r1["weights"][k]), k
    # env steps count both ranks: 2 ranks x 4 envs x 6 steps per update, 96 steps per stage -> 2 updates
    assert r0["steps"] == 2 * (2 * 4 * 6 * 2)
    single = trainer(tmp_path / "single", "checkpoint.interval_steps=0", "eval.interval_steps=0")
    single.run()
    single.close()
    assert any(not torch.equal(single.policy.state_dict()[k], r0["weights"][k]) for k in r0["weights"])


def test_dagger_init_from_starts_the_stage_from_a_checkpoint(tmp_path):
    # a curriculum's second run: its DAgger stage starts from the first run's weights (lr 0: they stay)
    first = trainer(tmp_path / "first", "stages=[dagger]")
    first.run()
    first.close()
    ckpt_dir = tmp_path / "first" / "checkpoints"
    saved = ckpt.load_checkpoint(ckpt_dir).weights
    second = trainer(tmp_path / "second", "stages=[dagger]", "dagger.lr=0.0", "model.context_length=4",
                     f"dagger.init_from={tmp_path / 'first'}", stop_after_updates=1)
    assert not all(torch.equal(saved[k], v) for k, v in weights(second).items())   # a fresh init differs
    second.run()
    second.close()
    got = weights(second)
    for k, v in saved.items():
        assert torch.equal(got[k], v), f"dagger.init_from did not load {k}"
    # weights of another model are refused, naming the file
    other = trainer(tmp_path / "other", "stages=[dagger]", "model.d_model=24", f"dagger.init_from={ckpt_dir}")
    with pytest.raises(ckpt.CheckpointError):
        other.run()
    other.close()
    # a missing one is refused before anything is built, naming the option
    with pytest.raises(FileNotFoundError, match=r"dagger.init_from=.*train the run it names first"):
        trainer(tmp_path / "none", "stages=[dagger]", f"dagger.init_from={tmp_path / 'missing'}")


class CountingExpertEnv(CorridorVectorEnv):
    """The corridor env, recording every expert query's labels."""

    def __init__(self, *a, **kw):
        super().__init__(*a, **kw)
        self.labels: list = []

    def expert_action(self, kind: str = "teacher"):
        out = super().expert_action(kind)
        self.labels.append(out.copy())
        return out


@pytest.mark.parametrize("coef", [0.0, 0.5])
def test_ppo_expert_coef_queries_the_expert_on_the_policys_own_states(tmp_path, coef):
    """ppo.expert_coef > 0: PPO's rollouts store the expert's label of every step (the policy still drives);
    0 (the default, OVON): PPO never queries the expert."""
    envs = []

    def make_counting_env(cfg, n, seed):
        envs.append(CountingExpertEnv(n, length=5, max_steps=8, size=8, seed=seed))
        return envs[-1]

    t = Trainer(tiny_cfg("stages=[ppo]", f"ppo.expert_coef={coef}"), out_dir=tmp_path, make_env=make_counting_env,
                make_policy=make_policy, evaluate=evaluate, stop_after_updates=2)
    t.run()
    t.close()
    labels = envs[0].labels
    if coef == 0.0:
        assert labels == []
        return
    assert len(labels) == 2 * t.T       # one query per step of each rollout
    assert torch.equal(t.buffer.expert, torch.as_tensor(np.stack(labels[-t.T:], 1)))
    assert not torch.equal(t.buffer.actions, t.buffer.expert)   # the policy's samples were executed, not the labels
    logged = [json.loads(l) for l in (tmp_path / "log.jsonl").read_text().splitlines()]
    assert any("expert_nll" in r for r in logged if r["tag"] == "train_ppo")
