"""Transfer fine-tune pilots on hssd homes: zero-shot, DAgger, PPO; val_seen SR/SPL (finetune_pilot_2026-12-23.json).

    python docs/transfer/ft_pilot.py RUN/checkpoints OUT STEPS zero,dagger,ppo 100
"""
import json, sys
from pathlib import Path
from lanav.study.transfer import finetune
from lanav.eval.loading import load_policy
from lanav.eval.evaluate import evaluate_checkpoint, EvalOptions
from lanav.sim.dataset import config_dataset_root

ck, out, steps, variants = sys.argv[1], Path(sys.argv[2]), int(sys.argv[3]), sys.argv[4].split(",")
n = int(sys.argv[5]) if len(sys.argv) > 5 else 100
base = load_policy(ck)
root = str(config_dataset_root(base.config.data, "hssd"))
opts = EvalOptions(splits=("val_seen",), num_episodes=n, num_envs=30, style="hssd", dataset_root=root, progress=False)
res = {}
for v in variants:
    if v == "zero":
        path = ck
    else:
        stages = tuple(v.split("+"))
        path = finetune(ck, out / f"ft_{v}_{steps}", steps, stages=stages, dataset_root=root)
    s = evaluate_checkpoint(str(path), opts, out / "eval", label=f"{v}_{steps}").summaries["val_seen"].to_json()
    res[v] = {k: s[k] for k in ("sr", "spl", "n") if k in s} or s
    print(v, steps, json.dumps(res[v]), flush=True)
(out / f"res_{steps}.json").write_text(json.dumps(res, indent=1))
