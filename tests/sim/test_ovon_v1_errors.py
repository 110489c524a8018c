"""OVON-v1 reading and writing at the edges, against hand-written content dicts (the published field list:
shared/reference/ovon-and-habitat.md): every validation error names the file, the episode and the field
with what was expected and what was given (the whole message is compared), optional fields take their
documented defaults, children's goals are added, shared goal lists are parsed once, and the writer's
refusals and file bytes."""

from __future__ import annotations

import copy
import gzip
import json
import math

import pytest

from lanav.sim import ovon_v1
from lanav.sim.ovon_v1 import (DatasetError, episodes_to_json, parse_content, read_content, read_split, split_dir,
                               write_episodes, write_json_gz)
from lanav.sim.types import Episode, Goal, ViewPoint

F = "c.json.gz"
SCENE = "hm3d/val/00800-TEEsavR23oF/TEEsavR23oF.basis.glb"
KEY = "TEEsavR23oF.basis.glb_sofa"
HOME = "val_seen/h1.home.json"          # an embedded scene: categories must be in lanav's vocabulary


def vp(x, z, iou=0.25, radius=1.0):
    return {"agent_state": {"position": [x, 0.1, z], "rotation": [0.0, 0.38268343, 0.0, 0.92387953]}, "iou": iou,
            "radius": radius}


def goal(cat="sofa", oid="s1", vps=None):
    return {"object_category": cat, "object_id": oid, "position": [1.0, 0.4, 2.0],
            "view_points": vps if vps is not None else [vp(1.5, 2.5)]}


def episode(eid="0", scene=SCENE, cat="sofa", children=None):
    return {"episode_id": eid, "scene_id": scene, "scene_dataset_config": "cfg.json",
            "start_position": [0.5, 0.1, -1.0], "start_rotation": [0.0, 0.0, 0.0, 1.0], "object_category": cat,
            "children_object_categories": children if children is not None else [],
            "info": {"geodesic_distance": 3.5, "euclidean_distance": 2.5}, "goals": []}


def content(eps=None, gbc=None):
    return {"episodes": eps if eps is not None else [episode()],
            "goals_by_category": gbc if gbc is not None else {KEY: [goal()]}}


def error_of(data, file=F) -> str:
    with pytest.raises(DatasetError) as err:
        parse_content(data, file, "val_seen")
    return str(err.value)


def edited(edit):
    data = content()
    edit(data, data["episodes"][0], data["goals_by_category"][KEY][0])
    return data


def test_dataset_error_names_file_episode_and_field():
    assert str(DatasetError("a/b.json.gz", "missing", "3", "info")) == "a/b.json.gz: episode '3': field 'info': missing"
    assert str(DatasetError("f", "bad")) == "f: bad"
    e = DatasetError("f", "bad", field="x")
    assert (e.file, e.episode_id, e.field, str(e)) == ("f", None, "x", "f: field 'x': bad")
    assert isinstance(e, ValueError)


# ----------------------------------------------------------------------------- the top level
@pytest.mark.parametrize("data, want", [
    ([], "c.json.gz: top level must be an object, got list"),
    ({"goals_by_category": {}}, "c.json.gz: field 'episodes': missing"),
    ({"episodes": {}}, "c.json.gz: field 'episodes': must be a list"),
    ({"episodes": [], "goals_by_category": []}, "c.json.gz: field 'goals_by_category': must be an object"),
    ({"episodes": [7]}, "c.json.gz: episode '<index 0>': field 'episode_id': missing"),
])
def test_top_level_errors(data, want):
    assert error_of(data) == want


def test_goals_by_category_is_optional_and_an_empty_file_has_no_episodes():
    assert parse_content({"episodes": []}, F) == []


# ----------------------------------------------------------------------------- episode fields
E0 = "c.json.gz: episode '0': "


@pytest.mark.parametrize("key", ["scene_id", "start_position", "start_rotation", "object_category", "info"])
def test_each_required_episode_field_missing_is_named(key):
    assert error_of(edited(lambda d, e, g: e.pop(key))) == E0 + f"field {key!r}: missing"


def test_missing_episode_id_names_the_index():
    data = content([episode("0"), episode("1")])
    del data["episodes"][1]["episode_id"]
    assert error_of(data) == "c.json.gz: episode '<index 1>': field 'episode_id': missing"


@pytest.mark.parametrize("edit, want", [
    (lambda d, e, g: d["episodes"].append(episode("0")),
     "field 'episode_id': duplicate episode id (ids are unique within a content file)"),
    (lambda d, e, g: e.update(object_category=5), "field 'object_category': expected a string, got 5"),
    (lambda d, e, g: e["info"].pop("geodesic_distance"), "field 'info.geodesic_distance': missing"),
    (lambda d, e, g: e["info"].update(geodesic_distance=None), "field 'info.geodesic_distance': missing"),
    (lambda d, e, g: e.update(info=3), "field 'info.geodesic_distance': missing"),
    (lambda d, e, g: e["info"].update(geodesic_distance="far"),
     "field 'info.geodesic_distance': expected a number, got 'far'"),
    (lambda d, e, g: e["info"].update(geodesic_distance=[1]),
     "field 'info.geodesic_distance': expected a number, got [1]"),
    (lambda d, e, g: e["info"].update(geodesic_distance="inf"),
     "field 'info.geodesic_distance': expected a finite number, got 'inf'"),
    (lambda d, e, g: e["info"].update(euclidean_distance="nan"),
     "field 'info.euclidean_distance': expected a finite number, got 'nan'"),
    (lambda d, e, g: e.update(start_position=[1.0, 2.0]),
     "field 'start_position': expected 3 finite numbers, got [1.0, 2.0]"),
    (lambda d, e, g: e.update(start_position=[1.0, 2.0, 3.0, 4.0]),
     "field 'start_position': expected 3 finite numbers, got [1.0, 2.0, 3.0, 4.0]"),
    (lambda d, e, g: e.update(start_position=[1.0, "NaN", 3.0]),
     "field 'start_position': expected 3 finite numbers, got [1.0, 'NaN', 3.0]"),
    (lambda d, e, g: e.update(start_position=["a", 2.0, 3.0]),
     "field 'start_position': expected 3 numbers, got ['a', 2.0, 3.0]"),
    (lambda d, e, g: e.update(start_position=5), "field 'start_position': expected 3 numbers, got 5"),
    (lambda d, e, g: e.update(start_rotation=[0.0, 0.0, 1.0]),
     "field 'start_rotation': expected 4 finite numbers, got [0.0, 0.0, 1.0]"),
    (lambda d, e, g: e.update(children_object_categories="sectional"),
     "field 'children_object_categories': expected a list of category names, got 'sectional'"),
    (lambda d, e, g: e.update(children_object_categories=["sectional", 3]),
     "field 'children_object_categories': expected a list of category names, got ['sectional', 3]"),
    (lambda d, e, g: e.update(goals={"a": 1}), "field 'goals': must be a list of goals"),
    (lambda d, e, g: d.update(goals_by_category={}),
     f"field 'goals': no goals: neither episode goals nor goals_by_category[{KEY!r}]"),
    (lambda d, e, g: d["goals_by_category"].update({KEY: []}),
     f"field 'goals': no goals: neither episode goals nor goals_by_category[{KEY!r}]"),
])
def test_episode_field_errors(edit, want):
    assert error_of(edited(edit)) == E0 + want


# ----------------------------------------------------------------------------- goal fields
G0 = E0 + f"field \"goals_by_category[{KEY!r}]."


@pytest.mark.parametrize("edit, want", [
    (lambda d, e, g: d["goals_by_category"].update({KEY: {"x": 1}}),
     E0 + f"field \"goals_by_category[{KEY!r}]\": must be a list of goals"),
    (lambda d, e, g: g.pop("object_category"), G0 + "object_category\": missing"),
    (lambda d, e, g: g.pop("object_id"), G0 + "object_id\": missing"),
    (lambda d, e, g: g.pop("position"), G0 + "position\": missing"),
    (lambda d, e, g: g.pop("view_points"), G0 + "view_points\": missing"),
    (lambda d, e, g: g.update(object_category=["sofa"]), G0 + "object_category\": expected a string, got ['sofa']"),
    (lambda d, e, g: g.update(position=[1.0, 2.0]), G0 + "position\": expected 3 finite numbers, got [1.0, 2.0]"),
    (lambda d, e, g: g.update(view_points=[]), G0 + "view_points\": goal 's1' has no view points"),
    (lambda d, e, g: g.update(view_points={"a": 1}), G0 + "view_points\": goal 's1' has no view points"),
    (lambda d, e, g: g["view_points"].append({"iou": 0.1}), G0 + "view_points[1].agent_state\": missing"),
    (lambda d, e, g: g["view_points"][0]["agent_state"].pop("position"),
     G0 + "view_points[0].agent_state.position\": missing"),
    (lambda d, e, g: g["view_points"][0]["agent_state"].pop("rotation"),
     G0 + "view_points[0].agent_state.rotation\": missing"),
    (lambda d, e, g: g["view_points"][0]["agent_state"].update(position=[1.0]),
     G0 + "view_points[0].agent_state.position\": expected 3 finite numbers, got [1.0]"),
    (lambda d, e, g: g["view_points"][0]["agent_state"].update(rotation=[0.0, 1.0]),
     G0 + "view_points[0].agent_state.rotation\": expected 4 finite numbers, got [0.0, 1.0]"),
    (lambda d, e, g: g["view_points"][0].update(iou="high"),
     G0 + "view_points[0].iou\": expected a number, got 'high'"),
    (lambda d, e, g: g["view_points"][0].update(radius="inf"),
     G0 + "view_points[0].radius\": expected a finite number, got 'inf'"),
])
def test_goal_field_errors(edit, want):
    assert error_of(edited(edit)) == want


def test_inline_goals_are_read_and_named_as_such():
    data = content(gbc={})
    data["episodes"][0]["goals"] = [goal(oid="in1")]
    (ep,) = parse_content(data, F)
    assert [g.object_id for g in ep.goals] == ["in1"]
    data["episodes"][0]["goals"] = [goal(vps=[])]
    assert error_of(data) == E0 + "field \"goals_by_category['goals'].view_points\": goal 's1' has no view points"


# ----------------------------------------------------------------------------- values and defaults
def test_values_defaults_and_children_goals():
    v0 = vp(1.5, 2.5, iou=0.3, radius=0.75)
    del v0["radius"]
    v1 = vp(-1.0, 4.0)
    del v1["iou"]
    gbc = {KEY: [goal(oid="s1", vps=[v0, v1]), goal(oid=7)],
           "TEEsavR23oF.basis.glb_sectional": [goal("sectional", "x1")]}
    e0 = episode("0", children=["sectional", "loveseat"])   # loveseat: no key in the file, adds nothing
    del e0["info"]["euclidean_distance"], e0["scene_dataset_config"], e0["children_object_categories"]
    e0["children_object_categories"] = ["sectional", "loveseat"]
    e1 = episode("1")
    e1["children_object_categories"] = None
    e1["goals"] = None
    eps = parse_content(content([e0, e1], gbc), F, "val_unseen")
    a, b = eps
    assert [g.object_id for g in a.goals] == ["s1", "7", "x1"] and [g.object_id for g in b.goals] == ["s1", "7"]
    assert a.children_object_categories == ["sectional", "loveseat"] and b.children_object_categories == []
    assert math.isnan(a.euclidean_distance) and b.euclidean_distance == 2.5 and a.geodesic_distance == 3.5
    assert a.scene_dataset_config == "" and b.scene_dataset_config == "cfg.json"
    assert a.split == b.split == "val_unseen" and a.episode_id == "0" and a.scene_id == SCENE
    assert a.start_position == (0.5, 0.1, -1.0) and a.start_rotation == (0.0, 0.0, 0.0, 1.0)
    s1 = a.goals[0]
    assert s1.object_category == "sofa" and s1.position == (1.0, 0.4, 2.0)
    assert s1.view_points == [ViewPoint((1.5, 0.1, 2.5), (0.0, 0.38268343, 0.0, 0.92387953), 0.3, 0.0),
                              ViewPoint((-1.0, 0.1, 4.0), (0.0, 0.38268343, 0.0, 0.92387953), 0.0, 1.0)]
    assert a.goals[0] is b.goals[0]        # one goal list per scene and category, parsed once


def test_numeric_ids_are_read_as_strings():
    data = content([episode(eid=12)])
    (ep,) = parse_content(data, F)
    assert ep.episode_id == "12"


# ----------------------------------------------------------------------------- embedded scenes
HOME_KEY = "h1.home.json_sofa"


@pytest.mark.parametrize("edit, want", [
    (lambda e, g: e.update(object_category="flux capacitor"),
     "field 'object_category': unknown category 'flux capacitor' (not a name or synonym in lanav.sim.vocabulary)"),
    (lambda e, g: g.update(object_category="flux capacitor"),
     f"field \"goals_by_category[{HOME_KEY!r}].object_category\": unknown category 'flux capacitor' "
     "(not in lanav.sim.vocabulary)"),
    (lambda e, g: g.update(object_category="bed"),
     f"field \"goals_by_category[{HOME_KEY!r}].object_category\": goal 's1' is a 'bed', not a 'sofa'"),
])
def test_embedded_scenes_check_categories_against_the_vocabulary(edit, want):
    data = content([episode(scene=HOME)], {HOME_KEY: [goal()]})
    edit(data["episodes"][0], data["goals_by_category"][HOME_KEY][0])
    assert error_of(data) == E0 + want


def test_embedded_synonyms_and_children_are_accepted():
    data = content([episode(scene=HOME, cat="couch", children=["bed"])],
                   {"h1.home.json_couch": [goal("sofa")], "h1.home.json_bed": [goal("bed", "b1")]})
    (ep,) = parse_content(data, F)
    assert [g.object_id for g in ep.goals] == ["s1", "b1"]
    # a real scene's categories are not checked against lanav's vocabulary
    (real,) = parse_content(content([episode(cat="flux capacitor")], {"TEEsavR23oF.basis.glb_flux capacitor":
                                                                       [goal("flux capacitor")]}), F)
    assert real.object_category == "flux capacitor"


# ----------------------------------------------------------------------------- legacy keys
def test_legacy_keys_load_with_one_notice_per_file(capsys, tmp_path):
    ovon_v1._NOTIFIED.clear()
    data = content([episode("0"), episode("1")], {"TEEsavR23oF_sofa": [goal()]})
    f = tmp_path / "legacy.json.gz"
    a = parse_content(data, f)
    parse_content(data, f)
    err = capsys.readouterr().err
    assert [g.object_id for g in a[0].goals] == ["s1"]
    assert err == (f"lanav: {f}: goals_by_category keyed by scene stem ('TEEsavR23oF_sofa', written by lanav before "
                   f"OVON-v1 format 2); loaded, but OVON's loader wants {KEY!r}: regenerate or rewrite it\n")
    data["goals_by_category"] = {"TEEsavR23oF_sofa": 5}
    assert error_of(data, tmp_path / "other.json.gz") == (
        f"{tmp_path / 'other.json.gz'}: episode '0': field \"goals_by_category['TEEsavR23oF_sofa']\": "
        "must be a list of goals")


# ----------------------------------------------------------------------------- files
def test_read_content_and_read_split(tmp_path):
    with pytest.raises(DatasetError, match=r"bad.json.gz: cannot read gzipped JSON: "):
        (tmp_path / "bad.json.gz").write_bytes(b"not gzip")
        read_content(tmp_path / "bad.json.gz")
    d = tmp_path / "val_unseen_hard"
    write_json_gz(d / "val_unseen_hard.json.gz", content([episode("9")]))        # episodes in the top-level file
    write_json_gz(d / "content" / "TEEsavR23oF.json.gz", content())
    files = read_split(tmp_path, "val_unseen")
    assert list(files) == [d / "val_unseen_hard.json.gz", d / "content" / "TEEsavR23oF.json.gz"]
    assert [e.episode_id for eps in files.values() for e in eps] == ["9", "0"]
    assert all(e.split == "val_unseen" for eps in files.values() for e in eps)
    (tmp_path / "val_seen").mkdir()
    write_json_gz(tmp_path / "val_seen" / "val_seen.json.gz", {"episodes": [], "goals_by_category": {}})
    with pytest.raises(FileNotFoundError) as err:
        read_split(tmp_path, "val_seen")
    assert str(err.value) == f"split 'val_seen' at {tmp_path / 'val_seen'} has no episodes (no content/*.json.gz)"
    # an empty content folder is an empty split, not an error
    (tmp_path / "train" / "content").mkdir(parents=True)
    write_json_gz(tmp_path / "train" / "content" / "a.json.gz", {"episodes": []})
    assert read_split(tmp_path, "train") == {tmp_path / "train" / "content" / "a.json.gz": []}


def test_split_dir_finds_both_names(tmp_path):
    (tmp_path / "val_unseen_easy").mkdir()
    (tmp_path / "val_unseen").mkdir()
    assert split_dir(tmp_path, "val_seen_synonyms") == tmp_path / "val_unseen_easy"
    assert split_dir(tmp_path, "val_unseen_easy") == tmp_path / "val_unseen_easy"
    assert split_dir(tmp_path, "val_unseen") == tmp_path / "val_unseen"        # our name first
    assert split_dir(str(tmp_path), "val_unseen_hard") == tmp_path / "val_unseen"
    with pytest.raises(FileNotFoundError) as err:
        split_dir(tmp_path, "train")
    assert str(err.value) == f"no folder for split 'train' under {tmp_path} (looked for ['train'])"
    (tmp_path / "val_unseen_easy").rmdir()
    with pytest.raises(FileNotFoundError, match=r"\['val_seen_synonyms', 'val_unseen_easy'\]"):
        split_dir(tmp_path, "val_seen_synonyms")


def _ep(eid="0", cat="sofa", goals=None, children=(), scene=SCENE):
    q = (0.0, 0.0, 0.0, 1.0)
    goals = goals if goals is not None else [Goal("sofa", "s1", (1.0, 0.4, 2.0), [ViewPoint((1.5, 0.1, 2.5), q, 0.2, 1.0)])]
    return Episode(eid, scene, (0.5, 0.1, -1.0), q, cat, goals, 3.5, 2.5, list(children), "cfg.json", "val_seen")


def test_writer_refusals_name_what_is_wrong():
    with pytest.raises(ValueError) as err:
        episodes_to_json([_ep("3"), _ep("3")])
    assert str(err.value) == (f"episode id '3' appears twice among the episodes of {SCENE!r}; OVON-v1 ids are unique "
                              "within a content file")
    child = Goal("loveseat", "l1", (0.0, 0.0, 0.0), [ViewPoint((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))])
    with pytest.raises(ValueError) as err:
        episodes_to_json([_ep("4", goals=[child], children=["loveseat"])])
    assert str(err.value) == (f"episode '4' of {SCENE!r} has no goal of its own category 'sofa' (only of its children "
                              "['loveseat'])")
    other = _ep("6")
    other.goals[0].object_id = "s2"
    with pytest.raises(ValueError) as err:
        episodes_to_json([_ep("5"), other])
    assert str(err.value) == (f"episodes of {SCENE!r} file different goals under {KEY!r} (episode '6'); OVON-v1 "
                              "shares one goal list per scene and category")


def test_writer_files_goals_and_fields_by_hand():
    child = Goal("loveseat", "l1", (0.0, 0.5, 0.0), [ViewPoint((0.25, 0.1, 0.75), (0.0, 1.0, 0.0, 0.0), 0.5, 2.0)])
    e = _ep("1", goals=_ep().goals + [child], children=["loveseat", "sectional"])
    js = episodes_to_json([e, _ep("2")])
    assert js["episodes"][0] == {
        "episode_id": "1", "scene_id": SCENE, "scene_dataset_config": "cfg.json", "start_position": [0.5, 0.1, -1.0],
        "start_rotation": [0.0, 0.0, 0.0, 1.0], "info": {"geodesic_distance": 3.5, "euclidean_distance": 2.5},
        "goals": [], "object_category": "sofa", "children_object_categories": ["loveseat", "sectional"]}
    assert js["goals_by_category"] == {
        KEY: [{"object_category": "sofa", "object_id": "s1", "position": [1.0, 0.4, 2.0],
               "view_points": [{"agent_state": {"position": [1.5, 0.1, 2.5], "rotation": [0.0, 0.0, 0.0, 1.0]},
                                "iou": 0.2, "radius": 1.0}]}],
        "TEEsavR23oF.basis.glb_loveseat": [{"object_category": "loveseat", "object_id": "l1", "position": [0.0, 0.5, 0.0],
                                            "view_points": [{"agent_state": {"position": [0.25, 0.1, 0.75],
                                                                             "rotation": [0.0, 1.0, 0.0, 0.0]},
                                                             "iou": 0.5, "radius": 2.0}]}]}
    assert [x["episode_id"] for x in js["episodes"]] == ["1", "2"]


def test_write_episodes_layout_bytes_and_refusals(tmp_path):
    d = write_episodes(tmp_path / "new", "val_seen", {SCENE: [_ep()]})
    assert d == tmp_path / "new" / "val_seen"
    assert sorted(p.relative_to(d).as_posix() for p in d.rglob("*")) == ["content", "content/TEEsavR23oF.json.gz",
                                                                         "val_seen.json.gz"]
    raw = (d / "content" / "TEEsavR23oF.json.gz").read_bytes()
    assert raw[4:8] == b"\x00\x00\x00\x00"                       # gzip mtime 0: identical content, identical bytes
    text = gzip.decompress(raw).decode()
    assert text == json.dumps(episodes_to_json([_ep()]), separators=(",", ":"))
    assert json.loads(gzip.decompress((d / "val_seen.json.gz").read_bytes())) == {"episodes": [],
                                                                                  "goals_by_category": {}}
    with pytest.raises(ValueError) as err:
        write_episodes(tmp_path, "test", {})
    assert str(err.value) == ("unknown split 'test'; expected one of ('train', 'val_seen', 'val_seen_synonyms', "
                              "'val_unseen')")
    with pytest.raises(ValueError) as err:
        write_episodes(tmp_path, "val_seen", {"other.glb": [_ep()]})
    assert str(err.value) == f"episode '0' has scene_id {SCENE!r} but is filed under 'other.glb'"
    b = "hm3d/train/x/TEEsavR23oF.glb"
    with pytest.raises(ValueError) as err:
        write_episodes(tmp_path, "val_seen", {SCENE: [_ep()], b: [_ep(scene=b)]})
    assert str(err.value) == f"scenes {SCENE!r} and {b!r} share the content file name 'TEEsavR23oF'.json.gz"


def test_parsing_leaves_the_file_data_unchanged():
    data = content()
    before = copy.deepcopy(data)
    parse_content(data, F)
    assert data == before


def test_split_label_defaults_to_empty_in_parse_and_read(tmp_path):
    """Episodes read without a split name carry split "" (the Episode default), from a dict and from a file."""
    (ep,) = parse_content(content(), F)
    assert ep.split == ""
    path = tmp_path / "c.json.gz"
    with gzip.open(path, "wt") as f:
        json.dump(content(), f)
    (ep,) = read_content(path)
    assert ep.split == ""
    (ep,) = read_content(path, "val_seen")
    assert ep.split == "val_seen"


def test_split_with_episodes_only_in_its_top_level_file_reads(tmp_path):
    """No content folder at all: the top-level file's episodes are the split (not 'no episodes')."""
    d = tmp_path / "val_seen"
    write_json_gz(d / "val_seen.json.gz", content([episode("7")]))
    files = read_split(tmp_path, "val_seen")
    assert list(files) == [d / "val_seen.json.gz"] and [e.episode_id for e in files[d / "val_seen.json.gz"]] == ["7"]


def test_embedded_scene_inline_and_child_goals_need_known_categories():
    """In an embedded scene every goal's category is checked against the vocabulary, inline goals and the
    children's goals included; a malformed children's goal table names the episode."""
    own = "h1.home.json_sofa"
    data = content([episode(scene=HOME)], {own: [goal()]})
    data["episodes"][0]["goals"] = [goal(cat="zzz")]
    assert error_of(data) == (E0 + "field \"goals_by_category['goals'].object_category\": unknown category 'zzz' "
                              "(not in lanav.sim.vocabulary)")
    data = content([episode(scene=HOME, children=["zzz"])], {own: [goal()], "h1.home.json_zzz": [goal(cat="zzz")]})
    assert error_of(data) == (E0 + "field \"goals_by_category['h1.home.json_zzz'].object_category\": unknown "
                              "category 'zzz' (not in lanav.sim.vocabulary)")
    data = content([episode(scene=HOME, children=["chair"])], {own: [goal()], "h1.home.json_chair": "notalist"})
    assert error_of(data) == E0 + "field \"goals_by_category['h1.home.json_chair']\": must be a list of goals"
