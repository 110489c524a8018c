"""Step ``transfer``: zero-shot on hssd-style homes, then fine-tuning there -> HSSD table, paired.

Both policies (the Transformer and WSLA main runs of the first seed) run the same hssd episodes before
and after fine-tuning (``lanav.study.transfer``: the checkpoint's last stage goes on there), so each
comparison is paired by episode: WSLA - Transformer zero-shot and fine-tuned (the paper's two claims),
and fine-tuned - zero-shot for each policy (what the fine-tuning bought)."""

from __future__ import annotations

from lanav.eval.metrics import paired_episodes
from lanav.study import evaluations as ev
from lanav.study.context import StudyContext
from lanav.study.transfer import finetune, finetune_record

SPLIT = "val_seen"


def run(ctx: StudyContext) -> dict:
    pair = ctx.state.pair(ctx.cfg.seeds[0])
    if pair is None:
        return {"skipped": "needs a transformer and a wsla run"}
    opts = ev.eval_options(ctx, ctx.cfg.transfer_episodes, splits=(SPLIT,), style="hssd")
    evals: dict[str, dict] = {"zero_shot": {}, "finetune": {}}
    stages = {}
    for bb, name in zip(("transformer", "wsla"), pair):
        ck = ctx.state.main_runs()[name]["checkpoint"]
        evals["zero_shot"][bb] = ev.evaluate(ctx, ck, opts, name, hssd=True)
        ft_dir = ctx.paths.run_dir(f"{name}_hssd-ft")
        ctx.log(f"transfer: fine-tune {name} on hssd homes for {ctx.cfg.transfer_finetune_steps} steps")
        root = finetune(ck, ft_dir, ctx.cfg.transfer_finetune_steps, make_env=ctx.make_train_env,
                        dataset_root=ctx.dataset_root("hssd"))
        stages[bb] = finetune_record(ft_dir)["stages"]
        evals["finetune"][bb] = ev.evaluate(ctx, str(root), opts, f"{name}_hssd-ft", hssd=True)
    recs = {s: {bb: e.records[SPLIT] for bb, e in d.items()} for s, d in evals.items()}
    out: dict = {s: {bb: e.summaries[SPLIT].to_json() for bb, e in d.items()} for s, d in evals.items()}
    out["paired"] = {
        "wsla-transformer": {s: paired_episodes(r["wsla"], r["transformer"]) for s, r in recs.items()},
        "finetune-zero_shot": {bb: paired_episodes(recs["finetune"][bb], recs["zero_shot"][bb]) for bb in recs["finetune"]},
    }
    out["setting"] = {"seed": int(ctx.cfg.seeds[0]), "steps": int(ctx.cfg.transfer_finetune_steps),
                      "episodes": int(ctx.cfg.transfer_episodes), "split": SPLIT,
                      "stages": stages}
    return out
