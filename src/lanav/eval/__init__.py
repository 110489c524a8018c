"""Evaluation and the paper's analyses (Simulation Experiment section) as commands.

``lanav eval CHECKPOINT...``   SR / SPL per split and their macro average (Table 1's Avg), seeds mean ± std
                               (``--seeds``), distance bins and Δ (``--compare``), context scaling
                               (``--l-test``), WSLA ablation (``--ablation``), efficiency (``--efficiency``),
                               paired trajectories and GIF (``--trajectories N --video``), transfer
                               (``--style hssd [--finetune-steps N]``). Resumable (per-episode JSONL).
``lanav study``                all of it on the embedded benchmark, trained from scratch, into a report folder.

Modules: records (per-episode JSONL), metrics (aggregation), runner (parallel resumable episodes),
context (l_test semantics and the bounded-memory actor), loading (checkpoint -> policy), evaluate
(the programmatic core), tables / report (markdown, HTML), efficiency, context_scaling, trajectories,
video, transfer, study, paper_numbers (the paper's numbers, in one place), fake_env (tests).
"""
