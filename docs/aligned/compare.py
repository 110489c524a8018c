"""WSLA vs Transformer on the cpu preset's two-stage recipe: per-split SR/SPL (mean +- std over seeds) and
paired per-episode differences (WSLA - Transformer, same episodes and seed, pooled over seeds; s.e. of the mean)."""
import json, math, sys
from pathlib import Path
import numpy as np
from lanav.eval.evaluate import EvalOptions, evaluate_checkpoint
from lanav.eval.loading import load_config
from lanav.sim.dataset import config_dataset_root

runs = {"wsla": ["runs/cpu_s0", "runs/cpu_s1", "runs/cpu_s2"],
        "transformer": ["runs/transformer_s0", "runs/transformer_s1", "runs/transformer_s2"]}
splits = ("val_seen", "val_seen_synonyms", "val_unseen")
N = int(sys.argv[1]) if len(sys.argv) > 1 else 300
root = str(config_dataset_root(load_config(runs["wsla"][0]).data, "default"))
opts = EvalOptions(splits=splits, num_episodes=N, num_envs=32, progress=False, dataset_root=root)
recs = {}
for b, paths in runs.items():
    for s, p in enumerate(paths):
        r = evaluate_checkpoint(p, opts, out_dir=f"runs/evals/{b}_s{s}")
        recs[(b, s)] = r.records
        print(b, s, {sp: round(r.summaries[sp].sr, 1) for sp in splits}, flush=True)
out = {"episodes_per_split": N, "dataset": root, "per_seed": {}, "mean_std": {}, "paired": {}}
for b in runs:
    for sp in splits + ("avg",):
        vals = []
        for s in range(3):
            rs = [x for k in (splits if sp == "avg" else (sp,)) for x in recs[(b, s)][k]]
            if sp == "avg":   # macro average over the splits
                vals.append((np.mean([np.mean([x.success for x in recs[(b, s)][k]]) for k in splits]),
                             np.mean([np.mean([x.spl for x in recs[(b, s)][k]]) for k in splits])))
            else:
                vals.append((np.mean([x.success for x in rs]), np.mean([x.spl for x in rs])))
        v = 100 * np.array(vals)
        out["per_seed"][f"{b}/{sp}"] = v.tolist()
        out["mean_std"][f"{b}/{sp}"] = {"sr": [float(v[:, 0].mean()), float(v[:, 0].std(ddof=1))],
                                        "spl": [float(v[:, 1].mean()), float(v[:, 1].std(ddof=1))]}
for sp in splits + ("all",):
    d = {"success": [], "spl": []}
    for s in range(3):
        for k in (splits if sp == "all" else (sp,)):
            a = {x.key: x for x in recs[("wsla", s)][k]}; t = {x.key: x for x in recs[("transformer", s)][k]}
            assert set(a) == set(t)
            for key in sorted(a):
                d["success"].append(a[key].success - t[key].success); d["spl"].append(a[key].spl - t[key].spl)
    out["paired"][sp] = {m: {"diff": 100 * float(np.mean(x)), "se": 100 * float(np.std(x, ddof=1) / math.sqrt(len(x))), "n": len(x)}
                         for m, x in d.items()}
Path("docs/aligned/wsla_vs_transformer_ppo.json").write_text(json.dumps(out, indent=1))
print(json.dumps(out["mean_std"], indent=0)); print(json.dumps(out["paired"], indent=0))
