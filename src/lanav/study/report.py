"""The study report: every table and figure of the paper's simulation section, ours beside the paper's.

Rendered from the study state (``study.json``) alone, so it can be rewritten at any time
(``lanav study --report-only``). Statements in the text are computed from the numbers (which backbone
is ahead, by how much, whether the paper's ordering holds); nothing is asserted that the numbers do
not say. Small budgets give noisy numbers: the episode counts are printed with every table.
"""

from __future__ import annotations

import html as html_lib
import json
import re
from pathlib import Path
from typing import Any, Mapping

from lanav.eval.metrics import VAL_SPLITS, mean_std_from_json, seed_row_from_json, summary_from_json
from lanav.sim.episodes import EpisodeRules
from lanav.study import paper_numbers as paper
from lanav.study.tables import (PAIRED_BIN_COLUMNS, PAIRED_SPLIT_COLUMNS, ablation_table, distance_table, fmt_number,
                                fmt_paired, hssd_table, is_clear, markdown_table, paired_table, table1)


def _section_setup(state: Mapping, elapsed: float | None) -> list[str]:
    c = state.get("config", {})
    pb = paper.PAPER_BUDGET
    lines = ["## What was run", "",
             markdown_table(["", "this study", "the paper"], [
                 ["benchmark", "embedded OVON (procedural homes, lanav.sim)", "HM3D-OVON (habitat-sim)"],
                 ["preset", str(c.get("preset")), "paper (d=512, 4 layers, SigLIP)"],
                 ["training per run", f"DAgger {c.get('train_steps')} + PPO {c.get('ppo_steps')} env steps"
                  + (f" (memory check: DAgger {c['memory_train_steps']})" if c.get("memory_train_steps") else ""),
                  f"DAgger {pb['dagger_steps'] / 1e6:.0f}M + PPO {pb['ppo_steps'] / 1e6:.0f}M steps"],
                 ["seeds", ", ".join(str(s) for s in c.get("seeds", []))
                  + (f" (memory check: {', '.join(str(s) for s in c['memory_seeds'] or c.get('seeds', [])[:1])})"
                     if "memory_seeds" in c else ""), str(pb["seeds"])],
                 ["episodes", _data_text(state), "HM3D-OVON: 1-30 m"],
                 ["episodes per split", f"{c.get('eval_episodes')}"
                  + (f" (memory check: {c['memory_episodes'] or 'all'})" if "memory_episodes" in c else ""), "~3,000"],
                 ["evaluation actions", {True: "argmax", False: "sampled (seeded)"}.get(
                     c.get("deterministic"), "not recorded (the study's default: sampled)"),
                  "sampled (habitat-baselines)"],
                 ["wall time of the steps (a step resumed after an interruption: its last sitting only)",
                  f"{elapsed / 60:.1f} min" if elapsed else "-", "8 x A100"],
             ]), "",
             "Paper numbers are from HM3D-OVON at the paper's budget; ours are from the embedded benchmark at a CPU budget "
             "several orders of magnitude smaller. Compare orderings and trends, not absolute values.", ""]
    return lines


def _data_text(state: Mapping) -> str:
    """Which episodes the study trained and evaluated on (from the pinned datasets' generation.json)."""
    out = []
    for key, root in (state.get("dataset_roots") or {}).items():
        meta = Path(root) / "generation.json"
        # datasets generated before generation.json recorded it used the generator's default (30 m)
        d = json.loads(meta.read_text()).get("max_geodesic", EpisodeRules().max_geodesic) if meta.exists() else None
        where = {"default": "training and evaluation", "hssd": "transfer",
                 "default-full": "distance bins"}.get(key, key)
        out.append(f"{where}: {key.replace('-full', '')} homes, starts 1-{d:g} m" if d else f"{where}: {Path(root).name}")
    return "; ".join(out) or "-"


def _section_table1(res: Mapping) -> list[str]:
    rows = [seed_row_from_json(r) for r in res["table1"]]
    n = next(iter(res["per_checkpoint"].values()))["splits"] if res["per_checkpoint"] else {}
    lines = ["## Table 1: policy backbones (SR / SPL per split, Avg = mean SR over the three splits)", "",
             table1(rows, VAL_SPLITS, n_episodes={k: v["n"] for k, v in n.items()}), ""]
    refs = res.get("references") or {}
    if refs:
        titles = {"teacher": "Expert (OVON teacher, privileged)", "random": "Random policy"}
        rrows = []
        for kind, d in refs.items():
            cells = [titles.get(kind, kind)]
            for sp in VAL_SPLITS:
                v = d["splits"].get(sp)
                cells += [fmt_number(v["sr"]), fmt_number(v["spl"])] if v else ["-", "-"]
            rrows.append(cells + [fmt_number(d["avg_sr"])])
        head = ["Reference (same episodes)"] + [f"{t} {m}" for t in ("VAL SEEN", "VAL SEEN SYN", "VAL UNSEEN") for m in ("SR", "SPL")] + ["Avg SR"]
        lines += [markdown_table(head, rrows), ""]
    ours = {r.backbone: r.avg_sr.mean for r in rows}
    if ours:
        order = sorted(ours, key=lambda b: -ours[b])
        text = paper.TITLES.get(order[0], order[0]) + f" ({ours[order[0]]:.1f})"
        for prev, b in zip(order, order[1:]):
            text += (" = " if abs(ours[prev] - ours[b]) < 0.05 else " > ") + f"{paper.TITLES.get(b, b)} ({ours[b]:.1f})"
        lines.append("Our ranking by Avg SR: " + text + ".")
        p_order = sorted([b for b in ours if b in paper.TABLE1], key=lambda b: -paper.TABLE1[b]["avg"][0])
        lines.append("The paper's ranking of the same backbones: " + " > ".join(paper.TITLES[b] for b in p_order) + ".")
        if "wsla" in ours and "transformer" in ours:
            d = ours["wsla"] - ours["transformer"]
            lines.append(f"WSLA - Transformer Avg SR: ours {d:+.1f}, paper {_paper_avg_delta('transformer'):+.1f}.")
        lines.append("")
    return lines + _paired_main(res.get("paired") or {})


def _paper_avg_delta(b: str, a: str = "wsla") -> float | None:
    """The paper's Table 1 Avg SR of ``a`` minus ``b``."""
    if a not in paper.TABLE1 or b not in paper.TABLE1:
        return None
    return paper.TABLE1[a]["avg"][0] - paper.TABLE1[b]["avg"][0]


PAIRED_NOTE = ("points ± one standard error of the mean paired difference, pooled over seeds, each seed's checkpoints on "
               "the same episodes; * = more than two standard errors from zero. The standard error counts episodes")
SEEDS_NOTE = "; the per-seed column says whether the seeds agree"


def _paired_main(paired: Mapping) -> list[str]:
    """WSLA minus every other backbone, episode by episode (eval_main's ``paired``)."""
    if not paired:
        return []
    rows = {f"WSLA - {paper.TITLES.get(b, b)}": v for b, v in paired.items()}
    deltas = {f"WSLA - {paper.TITLES.get(b, b)}": _paper_avg_delta(b) for b in paired}
    lines = [f"Paired differences, WSLA minus each backbone ({PAIRED_NOTE}{SEEDS_NOTE}):", "",
             paired_table(rows, PAIRED_SPLIT_COLUMNS, deltas), ""]
    if "transformer" in paired:
        lines += [paired_verdict("WSLA", "the Transformer", paired["transformer"]["all"], _paper_avg_delta("transformer")), ""]
    return lines


def paired_verdict(a: str, b: str, d: Mapping, paper_delta: float | None = None) -> str:
    """One sentence: is A - B (a ``paired_episodes`` result) clearly positive, clearly negative or neither?"""
    v = d["success"]
    if v["n"] == 0:
        return f"{a} vs {b}: no paired episodes."
    how = ("clearly higher" if v["diff"] > 0 else "clearly lower") if is_clear(v) else "not distinguishable (within two standard errors)"
    text = f"{a} - {b} SR over {v['n']} paired episodes: {v['diff']:+.1f} ± {v['se']:.1f} points: {a}'s SR is {how}"
    if paper_delta is not None:
        text += f"; the paper's Δ Avg SR: {paper_delta:+.1f}"
    return text + "."


def _section_distance(res: Mapping) -> list[str]:
    if "skipped" in res:
        return ["## Distance-stratified evaluation", "", f"Skipped: {res['skipped']}.", ""]
    a = {k: summary_from_json(v) for k, v in res["bins"]["wsla"].items()}
    b = {k: summary_from_json(v) for k, v in res["bins"]["transformer"].items()}
    pos = sum(1 for k in a if a[k].n and b[k].n and a[k].sr > b[k].sr)
    filled = sum(1 for k in a if a[k].n and b[k].n)
    where = "OVON's full 1-30 m episodes (the standard embedded benchmark)" if res.get("dataset") else "the study's episodes"
    lines = ["## Distance-stratified evaluation (pooled over seeds and splits; Δ = WSLA - Transformer)", "",
             f"On {where}: the same checkpoints as Table 1, {_n_pooled(res)} episodes per backbone.", "",
             distance_table("wsla", a, "transformer", b), "",
             f"WSLA's SR is higher in {pos} of the {filled} bins with episodes (the paper: 3 of 3, with Δ growing with distance).", ""]
    p = res.get("paired")
    if p:
        lines += [f"Paired by episode and seed ({PAIRED_NOTE}{SEEDS_NOTE}):", "",
                  paired_table({"WSLA - Transformer": p}, PAIRED_BIN_COLUMNS), ""]
        lines += ["By bin: " + "; ".join(f"{k}: " + paired_verdict("WSLA", "the Transformer", v).rstrip(".")
                                         for k, v in p["bins"].items() if v["success"]["n"]) + ".", ""]
    return lines


def _n_pooled(res: Mapping) -> str:
    return str(sum(v.get("n", 0) for v in res["bins"]["wsla"].values()))


def _section_memory(res: Mapping) -> list[str]:
    r = res["results"]
    ls = [k for k in r if k != "wsla_l_test"]

    def soft(k):
        sp = r[k]["splits"].values()
        return sum(v["soft_spl"] for v in sp) / max(len(sp), 1)

    rows = [[f"Transformer, l = {k}", fmt_number(r[k]["avg_sr"]), fmt_number(r[k]["avg_spl"]), fmt_number(soft(k))] for k in ls]
    if "wsla_l_test" in r:
        w = r["wsla_l_test"]
        rows.append(["WSLA main run, l_test = full", fmt_number(w["full"]["avg_sr"]), fmt_number(w["full"]["avg_spl"]), "-"])
        rows.append(["WSLA main run, same weights, l_test = 1 (memory cut)", fmt_number(w["1"]["avg_sr"]), fmt_number(w["1"]["avg_spl"]), "-"])
    lines = ["## Memory matters", "",
             f"The Transformers: the same budget ({res.get('train_steps', '?')} DAgger"
             + (f" + {res['ppo_steps']} PPO" if res.get("ppo_steps") else "") + " env steps each) and rollout "
             f"length ({res.get('rollout_length')} steps); only the attention window differs. The WSLA rows are a "
             "main run (Table 1's budget) evaluated with its memory cut at test time.", "",
             markdown_table(["Policy", "Avg SR", "Avg SPL", "Avg SoftSPL"], rows), ""]
    if len(ls) == 2 and res.get("paired"):
        lo, hi = sorted(ls, key=int)
        lines += [memory_verdict(res["paired"], lo, hi), ""]
        per = res.get("paired_per_seed") or {}
        if len(per) > 1:
            seeds = "; ".join(f"seed {s}: Avg SR {fmt_number(r[lo]['seeds'][s][0])} vs {fmt_number(r[hi]['seeds'][s][0])}, paired SR "
                              f"{p['success']['diff']:+.1f} ± {p['success']['se']:.1f}" for s, p in per.items())
            lines += [f"Each seed alone (l = {lo} vs l = {hi}): {seeds}. The pooled standard error counts episodes, "
                      "not seeds: the seeds agreeing is what says the gap is not one run's luck.", ""]
    seeds = max((len(r[k].get("seeds", {})) for k in ls), default=1) or 1
    lines += _start_sight_lines({f"Transformer, l = {k}": r[k]["start_sight"] for k in ls if r[k].get("start_sight")},
                                seeds)
    return lines


def _start_sight_lines(groups: Mapping[str, Mapping], seeds: int = 1) -> list[str]:
    """Success split by whether the goal is in sight from the start (lanav.study.start_sight); the
    groups pool ``seeds`` runs of every episode."""
    if not groups:
        return []
    first = next(iter(groups.values()))
    n_in, n_out = first["in_sight"]["episodes"] // seeds, first["out_of_sight"]["episodes"] // seeds
    rows = [[name, fmt_number(100 * g["in_sight"]["sr"]), fmt_number(100 * g["out_of_sight"]["sr"])] for name, g in groups.items()]
    share = 100 * n_out / max(n_in + n_out, 1)
    pooled = f", each run by {seeds} seeds, pooled" if seeds > 1 else ""
    return [f"Where the goal is out of sight from the start ({n_out} of {n_in + n_out} episodes, {share:.0f} %: no line of "
            "sight to any instance at any heading) the agent must search, and memory of what it searched helps; "
            f"where it is in sight, turning until it is seen suffices. SR (%) on each{pooled}:", "",
            markdown_table(["Policy", f"goal in sight ({n_in} episodes)", f"out of sight ({n_out} episodes)"], rows), ""]


def memory_verdict(paired: Mapping, l_lo, l_hi) -> str:
    """Does the longer memory clearly beat the shorter one, episode by episode? "Clearly": the mean
    paired difference (l_hi - l_lo over the same episodes) exceeds two standard errors. SR decides;
    SPL and SoftSPL say whether memory shortens the paths or brings the agent closer even where SR
    does not show it."""
    names = {"success": "SR", "spl": "SPL", "soft_spl": "SoftSPL"}
    parts, clear = [], {}
    for m, title in names.items():
        d = paired[m]
        clear[m] = d["diff"] > 0 and is_clear(d)
        parts.append(f"{title} {d['diff']:+.1f} ± {d['se']:.1f}")
    n = paired["success"]["n"]
    if clear["success"]:
        how = "clearly better in SR: memory matters on this benchmark"
    elif clear["spl"] or clear["soft_spl"]:
        better = " and ".join(names[m] for m in ("spl", "soft_spl") if clear[m])
        how = f"clearly better in {better} but not in SR: memory makes the agent more efficient, not yet more successful"
    elif paired["success"]["diff"] > 0:
        how = "better in SR, but within two standard errors: not clearly"
    else:
        how = "not better: at this budget the benchmark does not show that memory matters"
    return (f"l = {l_hi} minus l = {l_lo} over the same {n} episodes (points, ± one standard error of the paired "
            f"difference): {', '.join(parts)}. l = {l_hi} is {how}.")


def _context_training_text(res: Mapping) -> str:
    """What l_train meant in the sweep's training runs (``_ctxrollout_`` runs restart their context)."""
    if any("_ctxrollout_" in name for name in res.get("runs", {})):
        return ("In training, every run of this sweep restarted its context at every rollout (rollout.carry_state "
                "false, rollout length = l_train), so l_train bounds what every backbone saw in training.")
    return ("In training, l_train is the Transformer's window; for recurrent backbones it is the rollout (truncated "
            "back-propagation) length, since the trainer carried their state across rollouts.")


def _section_context(res: Mapping) -> list[str]:
    return ["## Context length (SR averaged over the splits against l_test, one curve per l_train)", "",
            "l_test: the Transformer's attention window; for recurrent backbones the output is recomputed from a zero "
            "state over the last l_test tokens (lanav.eval.context). l_test at or above the episode cap changes nothing. "
            + _context_training_text(res), "",
            f"Each point: SR ± one standard error (of the episodes' successes) over {res.get('episodes_per_split', '?')} "
            f"episodes per split, {_seeds_text(res.get('seeds', []))}.", "",
            res["table"], "", "![context scaling](context_scaling.png)", ""] + _context_paired(res.get("paired") or {})


def _seeds_text(seeds) -> str:
    if len(seeds) == 1:
        return f"seed {seeds[0]} only"
    return f"the mean over seeds {', '.join(str(s) for s in seeds)}" if seeds else "seeds not recorded"


def _context_paired(paired: Mapping) -> list[str]:
    """The longest l_train minus the shortest, at each l_test, per backbone (the paper: LA gains with
    l_train, the Transformer does not)."""
    if not paired:
        return []
    l_tests = sorted({int(k) for p in paired.values() for k in p})
    rows = []
    for bb, p in paired.items():
        lo, hi = next(iter(p.values()))["l_train"]
        rows.append([f"{paper.TITLES.get(bb, bb)}: l_train {hi} - {lo}"]
                    + [fmt_paired(p.get(str(lt))) for lt in l_tests] + [str(next(iter(p.values()))["success"]["n"])])
    return [f"Longer training context, paired by episode at each l_test ({PAIRED_NOTE}):", "",
            markdown_table(["A - B (SR)", *(f"l_test={lt}" for lt in l_tests), "pairs"], rows), ""]


def _section_ablation(res: Mapping) -> list[str]:
    ours = {k: mean_std_from_json(v) for k, v in res["avg_sr"].items() if v is not None}
    lines = ["## WSLA ablation (Avg SR)", "", ablation_table(ours), ""]
    if all(k in ours for k in ("none", "uniform", "learned")):
        seq = [ours[k].mean for k in ("none", "uniform", "learned")]
        if seq[0] < seq[1] < seq[2]:
            how = "increasing at each step, as in the paper"
        elif seq[0] == seq[1] == seq[2]:
            how = "flat: no difference between the variants at this budget"
        else:
            how = "not increasing at each step, unlike the paper"
        lines.append(f"Ours: {seq[0]:.1f} -> {seq[1]:.1f} -> {seq[2]:.1f} ({how}).")
        lines.append("")
    p = res.get("paired") or {}
    if p:
        names = paper.WSLA_ABLATION_TITLES
        rows = {f"{names[hi]} - {names[lo]}": v for k, v in p.items() for hi, lo in [k.split("-")]}
        deltas = {f"{names[hi]} - {names[lo]}": paper.WSLA_ABLATION[hi] - paper.WSLA_ABLATION[lo]
                  for k in p for hi, lo in [k.split("-")]}
        lines += [f"Each step of the ablation, paired ({PAIRED_NOTE}{SEEDS_NOTE}); the paper's Δ is of its Avg SR:", "",
                  paired_table(rows, PAIRED_SPLIT_COLUMNS, deltas), ""]
    return lines


def _section_efficiency(res: Mapping) -> list[str]:
    d = res["ours_dims"]
    pts = [r for r in res.get("paper_dims", []) if r.get("paper_gflops")]
    comp = [f"{r['backbone']} at l = {r['l']}: ours {r['gflops']:.3g} vs paper {r['paper_gflops']:g} GFLOPs "
            f"(ratio {r['gflops'] / r['paper_gflops']:.2f})" for r in pts]
    lines = ["## Efficiency (parameters and FLOPs per action; backbone only, lanav.backbones.cost)", "",
             "Paper dimensions (d = 512, 4 layers):", "", res["table_paper_dims"], "",
             "![efficiency](efficiency.png)", ""]
    if comp:
        lines += ["Against the paper's points: " + "; ".join(comp) + ". Our formula counts the backbone's matmuls "
                  "only (lanav.backbones.cost lists what is and is not counted); the paper does not state its counting "
                  "rule, so compare the growth with l rather than the absolute values.", ""]
    lines += [f"The study's dimensions (d = {d['d_model']}, {d['n_layers']} layers):", "", res["table_ours_dims"], "",
              "![efficiency, our dims](efficiency_ours.png)", "",
              "Transformer[recompute] re-runs the whole window each step (how the paper counts it); [kv_cache] is what "
              "our acting form does.", ""]
    return lines


def _section_trajectories(res: Mapping) -> list[str]:
    if "skipped" in res:
        return ["## Paired trajectories", "", f"Skipped: {res['skipped']}.", ""]
    lines = ["## Paired trajectories (red: Transformer, teal: WSLA; orange circle: start; crosses: ends; yellow: goal views)", ""]
    lines += [f"![{m}]({m})" for m in res["maps"]]
    if res.get("video"):
        lines += ["", f"Egocentric video of WSLA on the first episode: [{res['video']}]({res['video']})"]
    return lines + [""]


def _section_transfer(res: Mapping) -> list[str]:
    if "skipped" in res:
        return ["## Transfer to hssd-style homes", "", f"Skipped: {res['skipped']}.", ""]
    ours = {s: {p: summary_from_json(v) for p, v in res[s].items()} for s in ("zero_shot", "finetune")}
    lines = ["## Transfer to hssd-style homes (val_seen of the hssd-style dataset)", ""]
    st = res.get("setting")
    seeds = [str(s) for s in st.get("seeds", [st.get("seed")])] if st else []
    if st:      # (a state written before the paired comparisons has neither)
        per_bb: dict[str, set[str]] = {}     # stages by backbone (a state of several seeds holds them per seed)
        for k, v in st["stages"].items():
            for bb, s in (v.items() if isinstance(v, Mapping) else [(k, v)]):
                per_bb.setdefault(bb, set()).add(" + ".join(s))
        how = "; ".join(f"{bb}: {' / '.join(sorted(s))}" for bb, s in per_bb.items())
        whose = f"Seed {seeds[0]}'s" if len(seeds) == 1 else f"Seeds {', '.join(seeds)}: each seed's"
        lines += [f"{whose} Transformer and WSLA, {st['episodes']} episodes of {st['split']}; fine-tuning: "
                  f"{st['steps']:,} env steps on the hssd-style training homes, going on in the checkpoint's last stage "
                  f"({how}), as the paper fine-tunes for 60M steps."
                  + (" Rates pool the seeds (each ran the same episodes: the mean over seeds)." if len(seeds) > 1 else ""),
                  ""]
    lines += [hssd_table(ours), ""]
    if "paired" in res:
        titles = {"zero_shot": "zero-shot", "finetune": "fine-tuned"}
        labelled = [(f"WSLA - Transformer, {titles[s]}", "wsla-transformer", s) for s in res["paired"]["wsla-transformer"]]
        labelled += [(f"fine-tuned - zero-shot, {paper.TITLES.get(bb, bb)}", "finetune-zero_shot", bb)
                     for bb in res["paired"]["finetune-zero_shot"]]
        by_seed = res.get("paired_seeds") if len(seeds) > 1 else None     # each seed's column, when there are several
        rows = []
        for label, kind, key in labelled:
            d = res["paired"][kind][key]
            row = [label, fmt_paired(d, "success"), fmt_paired(d, "spl"), str(d["success"]["n"])]
            if by_seed:
                row.append(" / ".join(fmt_paired(by_seed[kind][key][s], "success") for s in seeds))
            rows.append(row)
        header = ["A - B", "SR", "SPL", "pairs"] + ([f"SR, seeds {' / '.join(seeds)}"] if by_seed else [])
        lines += [f"Paired by {'(seed, episode)' if len(seeds) > 1 else 'episode'} (points ± one standard error; "
                  "* more than two from zero):", "", markdown_table(header, rows), ""]
    return lines


def write_report(state: Mapping[str, Any], out_dir: str | Path, html: bool = True, elapsed: float | None = None) -> Path:
    """Write ``report.md`` (and ``report.html``) into ``out_dir`` from a study state."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    res = state.get("results", {})
    md = ["# LANav study report", ""]
    md += _section_setup(state, elapsed)
    sections = [("eval_main", _section_table1), ("distance", _section_distance), ("memory", _section_memory),
                ("context", _section_context), ("ablation", _section_ablation), ("efficiency", _section_efficiency),
                ("trajectories", _section_trajectories), ("transfer", _section_transfer)]
    for key, fn in sections:
        if key in res:
            md += fn(res[key])
        else:
            md += [f"## {key}", "", "Not run in this study.", ""]
    text = "\n".join(md)
    path = out / "report.md"
    path.write_text(text)
    if html:
        (out / "report.html").write_text(markdown_to_html(text))
    return path


def markdown_to_html(text: str) -> str:
    """A minimal renderer for what the report uses: headings, tables, images, links, paragraphs."""
    out = ["<html><head><meta charset='utf-8'><title>LANav study report</title><style>"
           "body{font-family:sans-serif;max-width:1100px;margin:auto} table{border-collapse:collapse}"
           "td,th{border:1px solid #bbb;padding:2px 6px;font-size:13px} img{max-width:100%}</style></head><body>"]
    lines = text.split("\n")
    i = 0

    def inline(s: str) -> str:
        s = html_lib.escape(s)
        s = re.sub(r"!\[([^\]]*)\]\(([^)]+)\)", r"<img alt='\1' src='\2'>", s)
        return re.sub(r"\[([^\]]*)\]\(([^)]+)\)", r"<a href='\2'>\1</a>", s)

    while i < len(lines):
        ln = lines[i]
        if ln.startswith("#"):
            n = len(ln) - len(ln.lstrip("#"))
            out.append(f"<h{n}>{inline(ln[n:].strip())}</h{n}>")
        elif ln.startswith("|"):
            rows = []
            while i < len(lines) and lines[i].startswith("|"):
                rows.append([c.strip() for c in lines[i].strip("|").split("|")])
                i += 1
            out.append("<table>")
            for j, r in enumerate(rows):
                if j == 1 and all(set(c) <= {"-"} for c in r):
                    continue
                tag = "th" if j == 0 else "td"
                out.append("<tr>" + "".join(f"<{tag}>{inline(c)}</{tag}>" for c in r) + "</tr>")
            out.append("</table>")
            continue
        elif ln.strip():
            out.append(f"<p>{inline(ln)}</p>")
        i += 1
    out.append("</body></html>")
    return "\n".join(out)
