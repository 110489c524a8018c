"""OVON-v1 IO: round trip, validation errors naming file/episode/field, real-file loading, default dataset
and its cache key."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest
from tests._ovon_release import load_gz as _load_json
from tests._ovon_release import save_gz as _save_json

from lanav.sim import dataset as dsmod
from lanav.sim.dataset import DatasetError, EpisodeDataset, generate_dataset, read_content
from lanav.sim.types import SPLITS

TINY = {s: (1, 6) for s in SPLITS}


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("ovon")
    generate_dataset(root, sizes=TINY, seed=3)
    return root


def _content(root: Path, split: str) -> Path:
    return sorted((root / split / "content").glob("*.json.gz"))[0]


def test_layout_matches_hm3d_ovon(tiny):
    for s in SPLITS:
        shell = _load_json(tiny / s / f"{s}.json.gz")
        assert shell == {"episodes": [], "goals_by_category": {}}
        data = _load_json(_content(tiny, s))
        assert set(data) == {"episodes", "goals_by_category"}
        e = data["episodes"][0]
        assert set(e) == {"episode_id", "scene_id", "scene_dataset_config", "start_position", "start_rotation", "info",
                          "goals", "object_category", "children_object_categories"}
        assert isinstance(e["episode_id"], str) and e["goals"] == []
        assert set(e["info"]) == {"geodesic_distance", "euclidean_distance"}
        assert len(e["start_position"]) == 3 and len(e["start_rotation"]) == 4
        key = f"{os.path.basename(e['scene_id'])}_{e['object_category']}"   # OVON's goals_key
        g = data["goals_by_category"][key][0]
        assert set(g) == {"object_category", "object_id", "position", "view_points"}
        vp = g["view_points"][0]
        assert set(vp) == {"agent_state", "iou", "radius"} and set(vp["agent_state"]) == {"position", "rotation"}
        assert (tiny / "scenes" / e["scene_id"]).exists()


def test_round_trip_write_read_equal(tiny, tmp_path):
    for s in SPLITS:
        ds = EpisodeDataset(tiny, s)
        assert len(ds) == 6 and all(e.split == s for e in ds.episodes)
        homes = {sid: ds.home(sid) for sid in ds.scene_ids}
        # the agreed signature: homes carry the specs they were generated from
        dsmod.write_split(tmp_path, s, {sid: ds.episodes_of(sid) for sid in ds.scene_ids}, homes)
        again = EpisodeDataset(tmp_path, s)
        assert again.episodes == ds.episodes
        # the rewritten content file is byte-identical (deterministic writer)
        assert _content(tmp_path, s).read_bytes() == _content(tiny, s).read_bytes()
        h2 = again.home(again.scene_ids[0])
        assert dsmod.home_checksum(h2) == dsmod.home_checksum(homes[ds.scene_ids[0]])
        assert (tmp_path / "scenes" / ds.scene_ids[0]).read_text() == (tiny / "scenes" / ds.scene_ids[0]).read_text()


def test_hm3d_disk_names_and_split_aliases(tiny, tmp_path):
    import shutil

    shutil.copytree(tiny / "val_seen_synonyms", tmp_path / "val_unseen_easy")
    (tmp_path / "val_unseen_easy" / "val_seen_synonyms.json.gz").rename(tmp_path / "val_unseen_easy" / "val_unseen_easy.json.gz")
    shutil.copytree(tiny / "scenes", tmp_path / "scenes")
    a = EpisodeDataset(tmp_path, "val_seen_synonyms")
    b = EpisodeDataset(tmp_path, "val_unseen_easy")
    assert a.episodes == b.episodes and a.split == b.split == "val_seen_synonyms"
    with pytest.raises(FileNotFoundError, match="no folder for split 'val_unseen'"):
        EpisodeDataset(tmp_path, "val_unseen")
    with pytest.raises(ValueError, match="unknown split"):
        EpisodeDataset(tmp_path, "test")


def _broken_copy(tiny: Path, tmp_path: Path, split: str, edit) -> tuple[Path, str]:
    import shutil

    shutil.copytree(tiny, tmp_path / "ds")
    p = _content(tmp_path / "ds", split)
    data = _load_json(p)
    eid = edit(data)
    _save_json(p, data)
    return p, eid


@pytest.mark.parametrize("case", ["missing_field", "unknown_category", "no_view_points", "missing_info_field",
                                  "bad_vector", "duplicate_id"])
def test_malformed_files_name_file_episode_and_field(tiny, tmp_path, case):
    def edit(data):
        e = data["episodes"][2]
        if case == "missing_field":
            del e["start_rotation"]
        elif case == "unknown_category":
            e["object_category"] = "flux capacitor"
        elif case == "no_view_points":
            key = f"{os.path.basename(e['scene_id'])}_{e['object_category']}"
            data["goals_by_category"][key][0]["view_points"] = []
        elif case == "missing_info_field":
            del e["info"]["geodesic_distance"]
        elif case == "bad_vector":
            e["start_position"] = [1.0, 2.0]
        elif case == "duplicate_id":
            e["episode_id"] = data["episodes"][1]["episode_id"]
        return e["episode_id"]

    p, eid = _broken_copy(tiny, tmp_path, "val_seen", edit)
    with pytest.raises(DatasetError) as err:
        EpisodeDataset(tmp_path / "ds", "val_seen")
    msg = str(err.value)
    assert str(p) in msg
    field = {"missing_field": "start_rotation", "unknown_category": "object_category", "no_view_points": "view_points",
             "missing_info_field": "info.geodesic_distance", "bad_vector": "start_position",
             "duplicate_id": "episode_id"}[case]
    assert field in msg
    if case == "no_view_points":
        # goal lists are shared: the error names the first episode using it and the goal key
        assert "goals_by_category" in msg and "episode '" in msg
    else:
        assert f"episode {eid!r}" in msg


def test_start_off_navigable_area_is_an_error_naming_the_episode(tiny, tmp_path):
    def edit(data):
        e = data["episodes"][1]
        e["start_position"] = [0.01, 0.0, 0.01]   # the home's corner: outside / wall
        return e["episode_id"]

    p, eid = _broken_copy(tiny, tmp_path, "train", edit)
    ds = EpisodeDataset(tmp_path / "ds", "train")  # structure is fine
    with pytest.raises(DatasetError, match=r"episode '%s'.*start_position.*off the navigable area" % eid) as err:
        ds.home(ds.scene_ids[0])
    assert str(p) in str(err.value)
    with pytest.raises(DatasetError):
        EpisodeDataset(tmp_path / "ds", "train", validate_geometry=True)


def test_changed_generator_is_detected(tiny, tmp_path):
    import shutil

    shutil.copytree(tiny, tmp_path / "ds")
    ds = EpisodeDataset(tmp_path / "ds", "val_seen")
    hp = tmp_path / "ds" / "scenes" / ds.scene_ids[0]
    rec = json.loads(hp.read_text())
    rec["checksum"] = "0" * 16
    hp.write_text(json.dumps(rec))
    with pytest.raises(DatasetError, match="checksum.*regenerate"):
        ds.home(ds.scene_ids[0])


def test_real_hm3d_ovon_files_load_without_a_simulator(tmp_path):
    # a minimal file in HM3D-OVON's own format (scene ids point to .glb scans, categories outside our vocabulary)
    vp = {"agent_state": {"position": [1.0, 0.1, 2.0], "rotation": [0, 0.38, 0, 0.92]}, "iou": 0.2, "radius": 1.0}
    goal = {"object_category": "wine rack", "object_id": "wine_rack_12", "position": [1.5, 0.5, 2.5], "view_points": [vp]}
    ep = {"episode_id": "17", "scene_id": "hm3d/val/00800-TEEsavR23oF/TEEsavR23oF.basis.glb",
          "scene_dataset_config": "data/scene_datasets/hm3d/hm3d_annotated_basis.scene_dataset_config.json",
          "start_position": [0.0, 0.1, 0.0], "start_rotation": [0, 0.7, 0, 0.7], "info": {"geodesic_distance": 3.2,
          "euclidean_distance": 2.9}, "goals": [], "object_category": "wine rack", "children_object_categories": []}
    d = tmp_path / "val_unseen_hard"
    (d / "content").mkdir(parents=True)
    _save_json(d / "val_unseen_hard.json.gz", {"episodes": [], "goals_by_category": {}})
    _save_json(d / "content" / "TEEsavR23oF.json.gz", {"episodes": [ep], "goals_by_category": {"TEEsavR23oF.basis.glb_wine rack": [goal]}})
    ds = EpisodeDataset(tmp_path, "val_unseen")
    assert len(ds) == 1
    e = ds.episodes[0]
    assert e.object_category == "wine rack" and e.goals[0].view_points[0].position == (1.0, 0.1, 2.0)
    assert e.geodesic_distance == 3.2
    with pytest.raises(RuntimeError, match="habitat-sim"):
        ds.home(e.scene_id)
    # a real file missing its goals is still an error naming the file
    _save_json(d / "content" / "TEEsavR23oF.json.gz", {"episodes": [ep], "goals_by_category": {}})
    with pytest.raises(DatasetError, match="TEEsavR23oF.json.gz.*episode '17'.*goals"):
        EpisodeDataset(tmp_path, "val_unseen")


def test_unreadable_file_is_an_error_naming_it(tmp_path):
    p = tmp_path / "x.json.gz"
    p.write_bytes(b"not gzip")
    with pytest.raises(DatasetError, match="x.json.gz"):
        read_content(p)


def test_subset_spreads_over_scenes(tiny, tmp_path):
    ds = EpisodeDataset(tiny, "train")
    sub = ds.subset(4)
    assert len(sub.episodes) == 4 and len(ds.episodes) == 6
    assert all(e in ds.episodes for e in sub.episodes)
    idx = [ds.episodes.index(e) for e in sub.episodes]
    assert idx == sorted(idx) and idx != [0, 1, 2, 3]  # dataset order, not a prefix
    assert ds.subset(4).episodes == sub.episodes and len(ds.subset(100).episodes) == 6
    assert sub.home(sub.episodes[0].scene_id) is ds.home(ds.episodes[0].scene_id)


def test_generation_is_deterministic(tiny, tmp_path):
    generate_dataset(tmp_path, sizes={"val_unseen": (1, 6)}, splits=["val_unseen"], seed=3)
    assert _content(tmp_path, "val_unseen").read_bytes() == _content(tiny, "val_unseen").read_bytes()
    generate_dataset(tmp_path / "other", sizes={"val_unseen": (1, 6)}, splits=["val_unseen"], seed=4)
    assert _content(tmp_path / "other", "val_unseen").read_bytes() != _content(tiny, "val_unseen").read_bytes()


def test_default_dataset_is_generated_once_into_the_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("LANAV_CACHE", str(tmp_path))
    sizes = {s: (1, 3) for s in SPLITS}
    root = dsmod.default_dataset(sizes=sizes, progress=False)
    assert root.parent == tmp_path / "datasets" and root.name.startswith("default-")
    assert (root / "generation.json").exists()
    stamp = (root / "generation.json").stat().st_mtime_ns
    calls = []
    monkeypatch.setattr(dsmod, "generate_dataset", lambda *a, **k: calls.append(1))
    assert dsmod.default_dataset(sizes=sizes, progress=False) == root
    assert not calls and (root / "generation.json").stat().st_mtime_ns == stamp
    assert not list(tmp_path.glob("datasets/.*tmp*")), "temporary build folder left behind"
    for s in SPLITS:
        assert len(EpisodeDataset(root, s)) == 3


def test_cli_generate(tmp_path, capsys):
    from lanav.cli import main

    rc = main(["sim", "generate", "--root", str(tmp_path), "--splits", "val_unseen", "--homes", "1",
               "--episodes-per-home", "3", "--seed", "1"])
    assert rc == 0
    out = capsys.readouterr().out
    assert "val_unseen: 1 homes, 3 episodes" in out and "rejected" in out
    assert len(EpisodeDataset(tmp_path, "val_unseen")) == 3
    with pytest.raises(SystemExit):
        main(["sim", "generate", "--root", str(tmp_path), "--splits", "test"])


def test_default_dataset_never_overwrites_a_given_folder(tiny, tmp_path):
    # an existing dataset (ours or HM3D-OVON's) is returned untouched
    assert dsmod.default_dataset(tiny, progress=False) == tiny
    hm3d = tmp_path / "hm3d"
    (hm3d / "val_seen" / "content").mkdir(parents=True)
    assert dsmod.default_dataset(hm3d, progress=False) == hm3d
    other = tmp_path / "other"
    other.mkdir()
    (other / "notes.txt").write_text("mine")
    with pytest.raises(ValueError, match="refusing"):
        dsmod.default_dataset(other, progress=False)
    assert (other / "notes.txt").read_text() == "mine"


def test_within_filters_by_start_distance_and_counts_the_rest(tmp_path):
    from lanav.sim.dataset import EpisodeDataset, generate_dataset

    generate_dataset(tmp_path, splits=["val_seen"], sizes={"val_seen": (1, 12)}, max_geodesic=6.0)
    ds = EpisodeDataset(tmp_path, "val_seen")
    d = sorted(e.geodesic_distance for e in ds.episodes)
    assert ds.episodes and max(d) <= 6.0 and min(d) >= 1.0
    cut = d[len(d) // 2]
    near = ds.within(cut)
    assert len(near.episodes) + near.dropped == len(ds.episodes) and near.dropped > 0
    assert all(e.geodesic_distance <= cut for e in near.episodes)
    assert ds.within(None) is ds
    with pytest.raises(ValueError, match="no episode of split 'val_seen'"):
        ds.within(0.5)
    with pytest.raises(ValueError, match="must be > 0"):
        ds.within(-1.0)
    with pytest.raises(ValueError, match="must exceed the minimum start distance"):
        generate_dataset(tmp_path / "b", splits=["val_seen"], sizes={"val_seen": (1, 2)}, max_geodesic=0.5)


def test_dataset_from_config_filters_a_given_root_and_checks_sizes(tmp_path):
    from lanav.config import DataConfig
    from lanav.sim.dataset import dataset_from_config, generate_dataset

    generate_dataset(tmp_path, splits=["val_seen"], sizes={"val_seen": (1, 12)})
    full = dataset_from_config(DataConfig(root=str(tmp_path)), "val_seen")
    cut = sorted(e.geodesic_distance for e in full.episodes)[5]
    near = dataset_from_config(DataConfig(root=str(tmp_path), max_start_distance=cut), "val_seen")
    assert 0 < len(near.episodes) < len(full.episodes) and near.dropped == len(full.episodes) - len(near.episodes)
    with pytest.raises(ValueError, match=r"data.sizes\['train'\] must map"):
        dataset_from_config(DataConfig(sizes={"train": [3]}), "train")


def test_goal_out_of_sight_dataset_from_config(tmp_path, monkeypatch):
    """data.goal_out_of_sight reaches the generator, is recorded, and has its own cache entry."""
    import json

    from lanav.config import DataConfig
    from lanav.study.start_sight import start_sight
    from lanav.sim.dataset import dataset_from_config

    monkeypatch.setenv("LANAV_CACHE", str(tmp_path))
    sizes = {s: [1, 6] for s in ("train", "val_seen", "val_seen_synonyms", "val_unseen")}
    hidden = dataset_from_config(DataConfig(sizes=sizes, max_start_distance=6.0, goal_out_of_sight=True), "val_seen")
    plain = dataset_from_config(DataConfig(sizes=sizes, max_start_distance=6.0), "val_seen")
    assert hidden.root != plain.root
    meta = json.loads((hidden.root / "generation.json").read_text())
    assert meta["goal_out_of_sight"] is True
    assert hidden.episodes and not any(start_sight(hidden).values())


def test_cache_key_covers_the_format_and_every_shaping_module(tmp_path):
    from lanav.sim import dataset_cache as cache

    names = {p.relative_to(Path(cache.__file__).parent).as_posix() for p in cache.shaping_files()}
    # the writers, the generators, the episode rules, geodesics, vocabulary and types shape the files
    assert {"dataset_cache.py", "ovon_v1.py", "home_file.py", "episodes.py", "geodesic.py", "vocabulary.py",
            "types.py", "homes/__init__.py", "homes/builder.py", "homes/default.py", "homes/hssd.py",
            "homes/furnish.py", "homes/raster.py"} <= names
    assert not {"dataset.py", "agent.py", "render.py"} & names   # reading and stepping code does not
    a, b = tmp_path / "a.py", tmp_path / "b.py"
    a.write_text("x = 1\n")
    b.write_text("y = 2\n")
    h = cache.source_hash([a, b])
    assert cache.source_hash([a, b]) == h
    b.write_text("y = 3\n")
    assert cache.source_hash([a, b]) != h


def test_a_changed_format_or_source_regenerates_and_never_reads_the_stale_cache(tmp_path, monkeypatch):
    from lanav.sim import dataset_cache as cache

    monkeypatch.setenv("LANAV_CACHE", str(tmp_path))
    built = []

    def fake_generate(root, **kw):   # records what was generated; the key logic is what is tested
        Path(root).mkdir(parents=True)
        (Path(root) / "generation.json").write_text(json.dumps({"format_version": cache.FORMAT_VERSION}))
        built.append(Path(root).name)

    monkeypatch.setattr(cache, "generate_dataset", fake_generate)
    sizes = {s: (1, 2) for s in SPLITS}
    first = dsmod.default_dataset(sizes=sizes, progress=False)
    assert dsmod.default_dataset(sizes=sizes, progress=False) == first and len(built) == 1
    monkeypatch.setattr(cache, "FORMAT_VERSION", cache.FORMAT_VERSION + 1)
    bumped = dsmod.default_dataset(sizes=sizes, progress=False)
    assert bumped != first and len(built) == 2
    assert json.loads((bumped / "generation.json").read_text())["format_version"] == cache.FORMAT_VERSION
    monkeypatch.setattr(cache, "source_hash", lambda files=None: "edited-code")
    edited = dsmod.default_dataset(sizes=sizes, progress=False)
    assert edited not in (first, bumped) and len(built) == 3
    assert first.exists()   # the stale entry is left on disk, but no longer found


def test_generation_records_the_format_and_source_hash(tiny):
    from lanav.sim import dataset_cache as cache

    meta = json.loads((tiny / "generation.json").read_text())
    assert meta["format_version"] == cache.FORMAT_VERSION == dsmod.FORMAT_VERSION
    assert meta["source_hash"] == cache.source_hash()


# ----------------------------------------------------------------------------- EpisodeDataset at its edges
def _hand_split(root: Path, split: str, n_by_scene: dict[str, int]) -> None:
    """Episodes of real-HM3D-style scenes (no homes needed): scene stem -> number of episodes."""
    from lanav.sim.ovon_v1 import write_json_gz

    vp = {"agent_state": {"position": [1.0, 0.1, 2.0], "rotation": [0.0, 0.0, 0.0, 1.0]}, "iou": 0.2, "radius": 1.0}
    write_json_gz(root / split / f"{split}.json.gz", {"episodes": [], "goals_by_category": {}})
    for stem, n in n_by_scene.items():
        sid = f"hm3d/val/{stem}/{stem}.basis.glb"
        eps = [{"episode_id": str(i), "scene_id": sid, "start_position": [0.0, 0.1, 0.0],
                "start_rotation": [0.0, 0.0, 0.0, 1.0], "object_category": "sofa",
                "info": {"geodesic_distance": 1.0 + i, "euclidean_distance": 1.0}, "goals": []} for i in range(n)]
        gbc = {f"{stem}.basis.glb_sofa": [{"object_category": "sofa", "object_id": "1", "position": [1.0, 0.4, 2.0],
                                           "view_points": [vp]}]}
        write_json_gz(root / split / "content" / f"{stem}.json.gz", {"episodes": eps, "goals_by_category": gbc})


def test_dataset_fields_split_names_and_scenes_root(tmp_path):
    _hand_split(tmp_path, "val_unseen", {"a": 2, "b": 3})
    (tmp_path / "val_unseen").rename(tmp_path / "val_unseen_hard")
    (tmp_path / "val_unseen_hard" / "val_unseen.json.gz").rename(tmp_path / "val_unseen_hard" / "val_unseen_hard.json.gz")
    ds = EpisodeDataset(str(tmp_path), "val_unseen_hard")
    assert ds.root == tmp_path and ds.split == "val_unseen" and ds.scenes_root == tmp_path / "scenes"
    assert len(ds) == 5 and ds.dropped == 0
    assert ds.scene_ids == ["hm3d/val/a/a.basis.glb", "hm3d/val/b/b.basis.glb"]
    assert [e.episode_id for e in ds.episodes_of("hm3d/val/b/b.basis.glb")] == ["0", "1", "2"]
    assert [(e.scene_id.split("/")[2], e.episode_id) for e in ds.episodes] == [("a", "0"), ("a", "1"), ("b", "0"),
                                                                              ("b", "1"), ("b", "2")]
    assert EpisodeDataset(tmp_path, "val_unseen", scenes_root=str(tmp_path / "s")).scenes_root == tmp_path / "s"
    with pytest.raises(ValueError) as err:
        EpisodeDataset(tmp_path, "test")
    assert str(err.value) == ("unknown split 'test'; expected one of ('train', 'val_seen', 'val_seen_synonyms', "
                              "'val_unseen') (or ('val_unseen_easy', 'val_unseen_hard'))")
    sid = ds.scene_ids[0]
    with pytest.raises(RuntimeError) as err:
        ds.home(sid)
    assert str(err.value) == (f"scene {sid!r} is a real HM3D scene: rendering it needs habitat-sim and the scan, "
                              "which the embedded simulator does not provide (its episodes and goals load fine)")
    ds.check_geometry()                      # real scenes are skipped, not an error


def test_missing_home_file_named_only_when_built(tiny, tmp_path):
    import shutil

    shutil.copytree(tiny, tmp_path / "ds")
    ds = EpisodeDataset(tmp_path / "ds", "val_seen")
    sid = ds.scene_ids[0]
    (tmp_path / "ds" / "scenes" / sid).unlink()
    ds = EpisodeDataset(tmp_path / "ds", "val_seen")           # no geometry check by default
    with pytest.raises(FileNotFoundError) as err:
        ds.home(sid)
    f = sorted((tmp_path / "ds" / "val_seen" / "content").glob("*.json.gz"))[0]
    assert str(err.value) == f"home file {tmp_path / 'ds' / 'scenes' / sid} for scene {sid!r} (episodes in {f}) not found"
    with pytest.raises(FileNotFoundError):
        EpisodeDataset(tmp_path / "ds", "val_seen", validate_geometry=True)
    good = EpisodeDataset(tiny, "val_seen")
    assert good.home(sid) is good.home(sid)                  # built once


def test_geometry_errors_name_file_episode_and_field(tiny):
    from dataclasses import replace as dc_replace

    from lanav.sim.dataset import check_episode_geometry

    ds = EpisodeDataset(tiny, "val_seen")
    e = ds.episodes[0]
    home = ds.home(e.scene_id)
    check_episode_geometry(home, e, "f.json.gz")
    with pytest.raises(DatasetError) as err:
        check_episode_geometry(home, dc_replace(e, start_position=(0.01, 0.0, 0.01)), "f.json.gz")
    assert str(err.value) == (f"f.json.gz: episode {e.episode_id!r}: field 'start_position': start (0.010, 0.010) is off "
                              f"the navigable area of {home.home_id!r}")
    bad_goal = dc_replace(e.goals[0], view_points=[])
    with pytest.raises(DatasetError) as err:
        check_episode_geometry(home, dc_replace(e, goals=[e.goals[0], bad_goal]), "f.json.gz")
    assert str(err.value) == (f"f.json.gz: episode {e.episode_id!r}: field 'goals.view_points': goal "
                              f"{bad_goal.object_id!r} has no view points")


def test_subset_round_robin_over_unequal_scenes(tmp_path):
    _hand_split(tmp_path, "train", {"a": 1, "b": 5, "c": 2})
    ds = EpisodeDataset(tmp_path, "train")
    for n, per_scene in ((0, (0, 0, 0)), (2, (1, 1, 0)), (3, (1, 1, 1)), (5, (1, 2, 2)), (6, (1, 3, 2)), (8, (1, 5, 2))):
        sub = ds.subset(n)
        got = [e.scene_id.split("/")[2] for e in sub.episodes]
        assert tuple(got.count(s) for s in "abc") == per_scene, n
        assert len({id(e) for e in sub.episodes}) == len(sub.episodes)          # no episode twice
        idx = [ds.episodes.index(e) for e in sub.episodes]
        assert idx == sorted(idx)
    assert len(ds.subset(100).episodes) == 8
    with pytest.raises(ValueError) as err:
        ds.subset(-1)
    assert str(err.value) == "subset size must be >= 0, got -1"


def test_within_keeps_order_and_names_the_shortest(tmp_path):
    _hand_split(tmp_path, "train", {"a": 3, "b": 2})      # geodesic distances 1, 2, 3 and 1, 2
    ds = EpisodeDataset(tmp_path, "train")
    near = ds.within(2.0)
    assert [e.geodesic_distance for e in near.episodes] == [1.0, 2.0, 1.0, 2.0] and near.dropped == 1
    assert ds.dropped == 0 and len(ds.episodes) == 5
    for bad in (0.0, -1.0):
        with pytest.raises(ValueError) as err:
            ds.within(bad)
        assert str(err.value) == f"max start distance must be > 0 metres (or None), got {bad}"
    with pytest.raises(ValueError) as err:
        ds.within(0.5)
    assert str(err.value) == f"no episode of split 'train' in {tmp_path} starts within 0.5 m (of 5; shortest 1.00 m)"


def test_config_dataset_root_wiring(tmp_path, monkeypatch, capsys):
    from lanav.config import DataConfig

    calls = []
    monkeypatch.setattr(dsmod, "default_dataset", lambda root, **kw: calls.append((root, kw)) or tmp_path / "made")
    data = DataConfig(root=str(tmp_path), style="default", max_start_distance=4.0, goal_out_of_sight=True,
                      sizes={"train": [2, 3]})
    assert dsmod.config_dataset_root(data) == tmp_path / "made"
    assert calls[-1] == (str(tmp_path), dict(style="default", sizes={"train": (2, 3)}, progress=False,
                                             max_geodesic=4.0, goal_out_of_sight=True))
    assert capsys.readouterr().err == ""
    dsmod.config_dataset_root(data, style="hssd", progress=True)          # another style: never the given root
    assert calls[-1][0] is None and calls[-1][1]["style"] == "hssd" and calls[-1][1]["progress"] is True
    gone = DataConfig(root=str(tmp_path / "gone"))
    dsmod.config_dataset_root(gone)
    assert calls[-1][0] is None and calls[-1][1]["sizes"] is None
    assert capsys.readouterr().err == (f"lanav: dataset {tmp_path / 'gone'} of the config does not exist here; using "
                                       "the embedded default dataset generated with the same settings\n")


def test_home_of_a_scene_without_episodes_in_this_split_loads(tiny):
    """A home file the split's episodes do not use (here a train home asked of val_seen) loads: there is no
    episode geometry to check against it."""
    train_scene = EpisodeDataset(tiny, "train").scene_ids[0]
    val = EpisodeDataset(tiny, "val_seen")
    assert train_scene not in val.scene_ids
    home = val.home(train_scene)
    assert home.home_id == EpisodeDataset(tiny, "train").home(train_scene).home_id
