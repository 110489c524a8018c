"""Step ``transfer``: zero-shot on hssd-style homes, then fine-tuning there -> HSSD table, paired.

For each transfer seed (``transfer_seeds``; default every seed of the study), that seed's Transformer and WSLA
main runs run the same hssd episodes before and after fine-tuning (``lanav.study.transfer``: the
checkpoint's last stage goes on there), so each comparison is paired by (seed, episode): WSLA -
Transformer zero-shot and fine-tuned (the paper's two claims), and fine-tuned - zero-shot for each
policy (what the fine-tuning bought); pooled over the seeds, each seed alone beside it. The table's
rates pool the seeds' episodes (every seed runs the same ones: the mean over seeds)."""

from __future__ import annotations

from lanav.eval.metrics import paired_episodes, paired_over_seeds, summarize
from lanav.study import evaluations as ev
from lanav.study.context import StudyContext
from lanav.study.plan import transfer_seeds
from lanav.study.transfer import finetune, finetune_record

SPLIT = "val_seen"
SETTINGS = ("zero_shot", "finetune")
BACKBONES = ("transformer", "wsla")


def run(ctx: StudyContext) -> dict:
    seeds = transfer_seeds(ctx.cfg)
    pairs = {s: ctx.state.pair(s) for s in seeds}
    missing = [s for s, p in pairs.items() if p is None]
    if missing:
        return {"skipped": f"needs a transformer and a wsla main run of seed(s) {missing}"}
    opts = ev.eval_options(ctx, ctx.cfg.transfer_episodes, splits=(SPLIT,), style="hssd")
    recs: dict[int, dict[str, dict]] = {}          # seed -> setting -> backbone -> records
    stages: dict[str, dict[str, list]] = {}
    for seed, pair in pairs.items():
        recs[seed] = {s: {} for s in SETTINGS}
        for bb, name in zip(BACKBONES, pair):
            ck = ctx.state.main_runs()[name]["checkpoint"]
            recs[seed]["zero_shot"][bb] = ev.evaluate(ctx, ck, opts, name, hssd=True).records[SPLIT]
            ft_dir = ctx.paths.run_dir(f"{name}_hssd-ft")
            ctx.log(f"transfer: fine-tune {name} on hssd homes for {ctx.cfg.transfer_finetune_steps} steps")
            root = finetune(ck, ft_dir, ctx.cfg.transfer_finetune_steps, make_env=ctx.make_train_env,
                            dataset_root=ctx.dataset_root("hssd"))
            stages.setdefault(str(seed), {})[bb] = finetune_record(ft_dir)["stages"]
            recs[seed]["finetune"][bb] = ev.evaluate(ctx, str(root), opts, f"{name}_hssd-ft", hssd=True).records[SPLIT]
    out: dict = {s: {bb: summarize([r for seed in seeds for r in recs[seed][s][bb]]).to_json()
                     for bb in BACKBONES} for s in SETTINGS}
    out["per_seed"] = {str(seed): {s: {bb: summarize(recs[seed][s][bb]).to_json() for bb in BACKBONES}
                                   for s in SETTINGS} for seed in seeds}
    comparisons = {   # kind -> setting or backbone -> seed -> (A's records, B's records)
        "wsla-transformer": {s: {seed: (recs[seed][s]["wsla"], recs[seed][s]["transformer"]) for seed in seeds}
                             for s in SETTINGS},
        "finetune-zero_shot": {bb: {seed: (recs[seed]["finetune"][bb], recs[seed]["zero_shot"][bb]) for seed in seeds}
                               for bb in BACKBONES},
    }
    out["paired"] = {kind: {k: paired_over_seeds(p) for k, p in d.items()} for kind, d in comparisons.items()}
    out["paired_seeds"] = {kind: {k: {str(seed): paired_episodes(a, b) for seed, (a, b) in p.items()}
                                  for k, p in d.items()} for kind, d in comparisons.items()}
    out["setting"] = {"seeds": [int(s) for s in seeds], "steps": int(ctx.cfg.transfer_finetune_steps),
                      "episodes": int(ctx.cfg.transfer_episodes), "split": SPLIT, "stages": stages}
    return out
