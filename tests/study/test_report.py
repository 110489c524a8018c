"""Efficiency sweep, context-scaling plot/table, markdown tables and the HTML renderer."""

import numpy as np
import pytest

from lanav.study import paper_numbers as paper
from lanav.study.context_scaling import context_table, plot_context_scaling
from lanav.study.efficiency import cost_sweep, efficiency_table, plot_efficiency
from lanav.eval.metrics import Summary, mean_std
from lanav.study.report import markdown_to_html
from lanav.study.tables import ablation_table, hssd_table, markdown_table


def test_cost_sweep_shapes_and_paper_column(tmp_path):
    rows = cost_sweep(("transformer", "wsla"), ls=(100, 1000), d_model=64, n_layers=2)
    by = {(r.backbone, r.l): r for r in rows}
    assert set(by) == {("transformer[kv_cache]", 100), ("transformer[kv_cache]", 1000), ("transformer[recompute]", 100),
                       ("transformer[recompute]", 1000), ("wsla", 100), ("wsla", 1000)}
    # recompute grows at least linearly with l and costs far more than the KV cache; WSLA does not depend on l
    assert by[("transformer[recompute]", 1000)].gflops > 9 * by[("transformer[recompute]", 100)].gflops
    for l in (100, 1000):
        assert by[("transformer[kv_cache]", l)].gflops < by[("transformer[recompute]", l)].gflops / 10
    assert by[("wsla", 1000)].gflops == by[("wsla", 100)].gflops
    assert by[("transformer[recompute]", 100)].paper_gflops == 3.52 and by[("transformer[kv_cache]", 100)].paper_gflops is None
    t = efficiency_table(rows, ls_shown=(100, 1000))
    assert "42.53" in t and "0.048" in t
    assert "42.53" not in efficiency_table(rows, ls_shown=(100, 1000), with_paper=False)
    assert plot_efficiency(rows, tmp_path / "e.png").stat().st_size > 1000


def test_context_outputs(tmp_path):
    curves = {"wsla": {32: {8: 10.0, 64: 12.0}, 64: {8: 11.0, 64: 15.0}}}
    t = context_table(curves)
    assert "l_test=64" in t and "15.0" in t
    assert plot_context_scaling(curves, tmp_path / "c.png").stat().st_size > 1000


def test_tables_and_html():
    with pytest.raises(ValueError, match="cells"):
        markdown_table(["a", "b"], [["1"]])
    abl = ablation_table({"none": mean_std([30.0, 32.0]), "learned": mean_std([40.0])})
    assert "31.0 ± 1.4" in abl and "34.6" in abl and "36.4" in abl
    s = Summary(10, 20.0, 5.0, 7.0, 1.0, 100.0)
    h = hssd_table({"zero_shot": {"wsla": s}})
    assert "29.17" in h and "20.00" in h
    html = markdown_to_html("# T\n\n| a | b |\n|---|---|\n| 1 | ![x](x.png) |\n\ntext [l](u)")
    assert "<table>" in html and "<img alt='x' src='x.png'>" in html and "<a href='u'>l</a>" in html
    assert html.count("<tr>") == 2


def test_paper_numbers_consistent():
    # Avg is the mean SR over the three splits, up to the paper's rounding
    for name, row in paper.TABLE1.items():
        if row["avg"] is None:
            continue
        m = (row["val_seen"][0] + row["val_seen_synonyms"][0] + row["val_unseen"][0]) / 3
        assert abs(m - row["avg"][0]) < 0.11, name
    for b, d in paper.DISTANCE.items():
        assert d["delta"][0] == pytest.approx(d["wsla"][0] - d["transformer"][0], abs=0.011)
    assert paper.WSLA_ABLATION["learned"] == paper.TABLE1["wsla"]["avg"][0]


def test_memory_verdict_needs_two_standard_errors():
    from lanav.study.report import memory_verdict

    def paired(sr, spl=(0.0, 1.0), soft=(0.0, 1.0), n=90):
        return {"success": {"diff": sr[0], "se": sr[1], "n": n}, "spl": {"diff": spl[0], "se": spl[1], "n": n},
                "soft_spl": {"diff": soft[0], "se": soft[1], "n": n}}

    assert "clearly better in SR" in memory_verdict(paired((12.0, 5.0)), 1, 100)
    assert "not clearly" in memory_verdict(paired((6.0, 5.0)), 1, 100)
    v = memory_verdict(paired((3.0, 4.0), soft=(9.0, 3.0)), 1, 100)
    assert "clearly better in SoftSPL but not in SR" in v
    v = memory_verdict(paired((-10.0, 4.0)), 1, 100)
    assert "not better" in v and "SR -10.0 ± 4.0" in v


def test_paired_episodes_matches_by_episode_and_refuses_mismatch():
    from lanav.eval.metrics import paired_episodes
    from lanav.eval.records import EpisodeRecord

    def recs(succ):
        return [EpisodeRecord(episode_id=str(i), split="val_seen", scene_id="s", success=float(v), spl=0.5 * v,
                              soft_spl=0.1) for i, v in enumerate(succ)]

    a, b = recs([1, 1, 0, 1]), recs([0, 1, 0, 0])
    p = paired_episodes(list(reversed(a)), b)          # order does not matter: episodes are matched by key
    d = 100.0 * np.array([1, 0, 0, 1])
    assert p["success"]["diff"] == pytest.approx(50.0) and p["success"]["n"] == 4
    assert p["success"]["se"] == pytest.approx(d.std(ddof=1) / 2)
    assert p["spl"]["diff"] == pytest.approx(25.0) and p["soft_spl"]["diff"] == pytest.approx(0.0)
    with pytest.raises(ValueError, match="same episodes"):
        paired_episodes(a[:3], b)


def test_setup_table_says_when_the_action_mode_was_not_recorded():
    from lanav.study.report import _section_setup

    missing = "\n".join(_section_setup({"config": {}}, None))
    assert "not recorded" in missing and "argmax" not in missing
    assert "sampled (seeded)" in "\n".join(_section_setup({"config": {"deterministic": False}}, None))
    assert "argmax" in "\n".join(_section_setup({"config": {"deterministic": True}}, None))


def test_context_section_says_what_l_train_meant():
    from lanav.study.report import _context_training_text

    assert "restarted its context" in _context_training_text({"runs": {"wsla_l32_ctxrollout_s0": {}}})
    assert "carried their state" in _context_training_text({"runs": {"wsla_l16_s0": {}}})


def _recs(succ, split="val_seen", dist=2.0):
    from lanav.eval.records import EpisodeRecord

    return [EpisodeRecord(episode_id=str(i), split=split, scene_id="s", success=float(v), spl=0.5 * v, soft_spl=0.1,
                          geodesic_distance=dist) for i, v in enumerate(succ)]


def test_paired_over_seeds_pools_every_seed_episode_as_a_pair():
    from lanav.eval.metrics import paired_episodes, paired_over_seeds

    # the same 3 episodes under two seeds: seed 0 A - B = (1, 0, 0), seed 1 = (0, -1, 1)
    pairs = {0: (_recs([1, 1, 0]), _recs([0, 1, 0])), 1: (_recs([0, 0, 1]), _recs([0, 1, 0]))}
    p = paired_over_seeds(pairs)
    d = 100.0 * np.array([1, 0, 0, 0, -1, 1])
    assert p["success"]["n"] == 6
    assert p["success"]["diff"] == pytest.approx(d.mean())
    assert p["success"]["se"] == pytest.approx(d.std(ddof=1) / np.sqrt(6))
    # unlike one paired_episodes call over both seeds' records, which refuses the repeated episode ids
    with pytest.raises(ValueError, match="more than once"):
        paired_episodes(pairs[0][0] + pairs[1][0], pairs[0][1] + pairs[1][1])
    with pytest.raises(ValueError, match="same episodes"):
        paired_over_seeds({0: (_recs([1, 1, 0]), _recs([0, 1]))})
    with pytest.raises(ValueError, match="at least one seed"):
        paired_over_seeds({})


def test_paired_by_split_and_bin_groups_pairs_and_keeps_empty_groups():
    import math

    from lanav.eval.metrics import paired_by_split_and_bin

    a = _recs([1, 1], "val_seen", 2.0) + _recs([1, 0], "val_unseen", 10.0)
    b = _recs([0, 1], "val_seen", 2.0) + _recs([1, 1], "val_unseen", 10.0)
    p = paired_by_split_and_bin({0: (a, b)}, ("val_seen", "val_seen_synonyms", "val_unseen"))
    assert p["all"]["success"]["n"] == 4 and p["all"]["success"]["diff"] == pytest.approx(0.0)
    assert p["splits"]["val_seen"]["success"]["diff"] == pytest.approx(50.0)
    assert p["splits"]["val_unseen"]["success"]["diff"] == pytest.approx(-50.0)
    assert p["splits"]["val_seen_synonyms"]["success"]["n"] == 0
    assert math.isnan(p["splits"]["val_seen_synonyms"]["success"]["diff"])
    assert p["bins"]["0-8m"]["success"]["diff"] == pytest.approx(50.0)
    assert p["bins"]["8-15m"]["success"]["diff"] == pytest.approx(-50.0) and p["bins"]["15m+"]["success"]["n"] == 0
    assert set(p["seeds"]) == {"0"} and p["seeds"]["0"]["success"]["n"] == 4


def test_point_se_is_the_standard_error_of_the_split_average():
    from lanav.study.context_scaling import context_se, point_se

    x, y = np.array([1, 0, 0, 1.0]), np.array([1, 1, 1, 0.0])
    evals = [{"val_seen": _recs(x), "val_unseen": _recs(y, "val_unseen")}]
    want = 100 * np.sqrt(x.var(ddof=1) / 4 + y.var(ddof=1) / 4) / 2
    assert point_se(evals) == pytest.approx(want)
    curves, se = {"wsla": {32: {8: 10.0, 64: 12.0}}}, {"wsla": {32: {8: 1.5, 64: 2.0}}}
    assert "12.0 ± 2.0" in context_table(curves, se)
    assert context_se({"wsla": {32: {8: evals}}}) == {"wsla": {32: {8: pytest.approx(want)}}}


def test_context_paired_is_the_longest_minus_the_shortest_l_train_per_l_test():
    from lanav.study.context_scaling import context_paired

    def ev(succ):
        return {"val_seen": _recs(succ)}

    # two seeds (checkpoints) per l_train; l_train 64 - 16 at l_test 8: seed 0 (1, 0), seed 1 (0, 1) -> 50 %
    recs = {"wsla": {16: {8: [ev([0, 0]), ev([1, 0])]}, 32: {8: [ev([1, 1]), ev([1, 1])]},
                     64: {8: [ev([1, 0]), ev([1, 1])]}},
            "gru": {32: {8: [ev([1, 1])]}}}                    # one l_train: nothing to compare
    p = context_paired(recs)
    assert set(p) == {"wsla"} and p["wsla"]["8"]["l_train"] == [16, 64]
    assert p["wsla"]["8"]["success"]["n"] == 4 and p["wsla"]["8"]["success"]["diff"] == pytest.approx(50.0)


def test_paired_cells_star_what_is_two_standard_errors_away():
    from lanav.study.report import paired_verdict
    from lanav.study.tables import PAIRED_SPLIT_COLUMNS, fmt_paired, paired_table

    clear = {"success": {"diff": 5.0, "se": 2.0, "n": 900}}
    close = {"success": {"diff": 3.0, "se": 2.0, "n": 900}}
    assert fmt_paired(clear) == "+5.0 ± 2.0*" and fmt_paired(close) == "+3.0 ± 2.0"
    assert fmt_paired({"success": {"diff": float("nan"), "se": float("nan"), "n": 0}}) == "-"
    assert "clearly higher" in paired_verdict("WSLA", "B", clear)
    assert "clearly lower" in paired_verdict("WSLA", "B", {"success": {"diff": -5.0, "se": 2.0, "n": 9}})
    assert "not distinguishable" in paired_verdict("WSLA", "B", close, 6.3) and "+6.3" in paired_verdict("W", "B", close, 6.3)
    m = {"success": {"diff": 1.0, "se": 0.4, "n": 10}, "spl": {"diff": -1.0, "se": 1.0, "n": 10},
         "soft_spl": {"diff": 0.0, "se": 1.0, "n": 10}}
    row = {"all": m, "splits": {"val_seen": m}, "seeds": {"0": m}}
    t = paired_table({"WSLA - X": row}, PAIRED_SPLIT_COLUMNS, {"WSLA - X": 6.3})
    assert "| WSLA - X | +1.0 ± 0.4* | - | - | +1.0 ± 0.4* | -1.0 ± 1.0 | +0.0 ± 1.0 | 10 | 0: +1.0 ± 0.4* | +6.3 |" in t


def test_transfer_section_renders_states_of_every_version():
    """States written before the paired comparisons (no setting), with one seed (setting.seed, stages by
    backbone) and with several seeds (setting.seeds, stages by seed, per-seed pairs) all render."""
    from lanav.study.report import _section_transfer

    summ = {"n": 4, "sr": 50.0, "spl": 20.0, "soft_spl": 30.0, "distance_to_goal": 1.0, "num_steps": 40.0}
    base = {s: {"transformer": summ, "wsla": summ} for s in ("zero_shot", "finetune")}
    d = {m: {"diff": 25.0, "se": 10.0, "n": 4} for m in ("success", "spl", "soft_spl")}
    paired = {"wsla-transformer": {"zero_shot": d, "finetune": d}, "finetune-zero_shot": {"transformer": d, "wsla": d}}
    old = "\n".join(_section_transfer(base))
    assert "| Zero-shot | Transformer | 50.00" in old and "Paired by" not in old
    one = "\n".join(_section_transfer({**base, "paired": paired, "setting": {
        "seed": 0, "steps": 100, "episodes": 4, "split": "val_seen", "stages": {"transformer": ["ppo"], "wsla": ["ppo"]}}}))
    assert "Seed 0's Transformer and WSLA, 4 episodes" in one and "(transformer: ppo; wsla: ppo)" in one
    assert "Paired by episode" in one and "| WSLA - Transformer, zero-shot | +25.0 ± 10.0* |" in one
    assert "SR, seeds" not in one
    d2 = {**d, "success": {"diff": 10.0, "se": 10.0, "n": 4}}
    two = "\n".join(_section_transfer({**base, "paired": paired, "setting": {
        "seeds": [0, 2], "steps": 100, "episodes": 4, "split": "val_seen",
        "stages": {"0": {"transformer": ["ppo"], "wsla": ["ppo"]}, "2": {"transformer": ["ppo"], "wsla": ["ppo"]}}},
        "paired_seeds": {k: {kk: {"0": d, "2": d2} for kk in v} for k, v in paired.items()}}))
    assert "Seeds 0, 2: each seed's Transformer and WSLA" in two and "(transformer: ppo; wsla: ppo)" in two
    assert "Paired by (seed, episode)" in two and "SR, seeds 0 / 2" in two
    assert "| fine-tuned - zero-shot, WSLA | +25.0 ± 10.0* | +25.0 ± 10.0* | 4 | +25.0 ± 10.0* / +10.0 ± 10.0 |" in two
