"""Embedded home files against the field list of lanav.sim.home_file's docstring, written out here: the
record's fields and values, the checksum recomputed by hand, the file written as indented JSON with nothing
left behind, and every refusal of a malformed or stale file naming the file and the field."""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict

import numpy as np
import pytest

from lanav.sim import vocabulary as vocab
from lanav.sim.home_file import HOME_FORMAT, home_checksum, home_record, load_home, spec_records, write_homes
from lanav.sim.homes import ObjectSpec, generate_home
from lanav.sim.ovon_v1 import DatasetError

SPECS = [ObjectSpec("sofa", vocab.appearance("sofa"), ("living_room",), 2),
         ObjectSpec("bed", vocab.appearance("bed"), ("bedroom", "living_room"), 1)]


@pytest.fixture(scope="module")
def home():
    h = generate_home("default", 3, SPECS, agent_radius=0.2, cell_size=0.1)
    h.generation_info["object_specs"] = spec_records(SPECS)
    return h


def checksum_by_hand(h) -> str:
    sha = hashlib.sha256()
    for a in (h.cells, h.navigable, h.object_index):
        sha.update(np.ascontiguousarray(a).tobytes())
    sha.update(repr([(o.object_id, o.category, tuple(np.round(o.center, 4))) for o in h.objects]).encode())
    return sha.hexdigest()[:16]


def test_spec_records_and_home_record_fields(home):
    by_hand = [{"category": "sofa", "appearance": asdict(vocab.appearance("sofa")), "rooms": ["living_room"], "count": 2},
               {"category": "bed", "appearance": asdict(vocab.appearance("bed")), "rooms": ["bedroom", "living_room"],
                "count": 1}]
    assert spec_records(SPECS) == by_hand
    rec = home_record(home, SPECS)
    assert rec == {"format": "lanav-home-v1", "home_id": "default_3", "style": "default", "seed": 3,
                   "agent_radius": 0.2, "cell_size": 0.1, "vocab_hash": vocab.VOCAB_HASH,
                   "checksum": checksum_by_hand(home), "objects": by_hand}
    assert HOME_FORMAT == "lanav-home-v1" and len(rec["checksum"]) == 16
    assert home_record(home) == rec            # the specs recorded in generation_info
    bare = generate_home("default", 3, SPECS, agent_radius=0.2)
    with pytest.raises(ValueError) as err:
        home_record(bare)
    assert str(err.value) == ("home 'default_3': its object specs are unknown (pass specs=...); they are needed to "
                              "regenerate it")


def test_checksum_covers_every_array_and_the_objects(home):
    base = home_checksum(home)
    assert base == checksum_by_hand(home)
    for name in ("cells", "navigable", "object_index"):
        a = getattr(home, name)
        flat = a.reshape(-1)
        old = flat[7].copy()
        flat[7] = (not old) if a.dtype == bool else old + 1
        assert home_checksum(home) != base, name
        flat[7] = old
    o = home.objects[0]
    old = o.center
    o.center = np.asarray(old) + 0.001
    assert home_checksum(home) != base
    o.center = old
    assert home_checksum(home) == base


def test_write_and_load_round_trip(home, tmp_path):
    sid = "val_seen/default_3.home.json"
    write_homes(tmp_path, {sid: home}, {sid: SPECS})
    p = tmp_path / "scenes" / sid
    assert p.read_text() == json.dumps(home_record(home, SPECS), indent=1)
    assert sorted(x.name for x in p.parent.iterdir()) == ["default_3.home.json"]   # no temporary file left
    back = load_home(str(p))
    assert home_checksum(back) == home_checksum(home) and back.home_id == home.home_id
    assert back.agent_radius == 0.2 and back.cell_size == 0.1
    assert back.generation_info["object_specs"] == spec_records(SPECS)
    write_homes(tmp_path / "b", {sid: home})                                        # specs from generation_info
    assert (tmp_path / "b" / "scenes" / sid).read_text() == p.read_text()
    other = "val_seen/other.home.json"                                              # two homes in one folder
    write_homes(tmp_path / "c", {sid: home, other: home})
    assert sorted(x.name for x in (tmp_path / "c" / "scenes" / "val_seen").iterdir()) == ["default_3.home.json",
                                                                                       "other.home.json"]


@pytest.fixture()
def record_file(home, tmp_path):
    rec = home_record(home, SPECS)
    p = tmp_path / "h.home.json"

    def write(edit):
        r = json.loads(json.dumps(rec))
        edit(r)
        p.write_text(json.dumps(r))
        return p
    return write


@pytest.mark.parametrize("key", ["format", "style", "seed", "agent_radius", "cell_size", "objects", "checksum"])
def test_missing_record_field_is_named(record_file, key):
    p = record_file(lambda r: r.pop(key))
    with pytest.raises(DatasetError) as err:
        load_home(p)
    assert str(err.value) == f"{p}: field {key!r}: missing"


@pytest.mark.parametrize("edit, field, message", [
    (lambda r: r.update(format="lanav-home-v0"), "format", "expected 'lanav-home-v1', got 'lanav-home-v0'"),
    (lambda r: r["objects"][1]["appearance"].pop("primary_rgb"), "objects[1]", "malformed object spec: 'primary_rgb'"),
    (lambda r: r["objects"][0].pop("count"), "objects[0]", "malformed object spec: 'count'"),
    (lambda r: r["objects"][0]["appearance"].update(height="tall"), "objects[0]",
     "malformed object spec: could not convert string to float: 'tall'"),
    (lambda r: r["objects"][0].update(rooms=None), "objects[0]", "malformed object spec: 'NoneType' object is not iterable"),
])
def test_malformed_record_is_named(record_file, edit, field, message):
    p = record_file(edit)
    with pytest.raises(DatasetError) as err:
        load_home(p)
    assert str(err.value) == f"{p}: field {field!r}: {message}"


def test_stale_record_and_defaults(record_file, home):
    p = record_file(lambda r: r.update(checksum="0" * 16))
    with pytest.raises(DatasetError) as err:
        load_home(p)
    assert str(err.value) == (f"{p}: field 'checksum': regenerated home differs from the stored one (checksum "
                              f"{home_checksum(home)} != 0000000000000000): the home generator changed since this "
                              "dataset was written; regenerate it")
    # elevation is optional (0: on the floor), as every appearance here has
    assert all(s.appearance.elevation == 0.0 for s in SPECS)
    p = record_file(lambda r: [o["appearance"].pop("elevation") for o in r["objects"]])
    assert home_checksum(load_home(p)) == home_checksum(home)
    # a wrong seed regenerates a different home: refused
    p = record_file(lambda r: r.update(seed=4))
    with pytest.raises(DatasetError, match="field 'checksum'"):
        load_home(p)


def test_unreadable_home_file_names_it(tmp_path):
    p = tmp_path / "x.home.json"
    p.write_text("{not json")
    with pytest.raises(DatasetError) as err:
        load_home(p)
    assert str(err.value).startswith(f"{p}: cannot read home file: Expecting property name")
    with pytest.raises(DatasetError, match=r"missing.home.json: cannot read home file: \[Errno 2\]"):
        load_home(tmp_path / "missing.home.json")


def test_round_trip_keeps_a_non_default_cell_size_and_the_given_specs(tmp_path):
    """cell_size other than the generator's default survives the file; specs passed to write_homes win over
    the home's generation_info (here a wrong one, which would not regenerate the home)."""
    h = generate_home("default", 4, SPECS, agent_radius=0.2, cell_size=0.125)
    h.generation_info["object_specs"] = spec_records(SPECS[:1])
    sid = "val_seen/default_4.home.json"
    write_homes(tmp_path, {sid: h}, {sid: SPECS})
    back = load_home(str(tmp_path / "scenes" / sid))
    assert back.cell_size == 0.125 and home_checksum(back) == home_checksum(h)
    assert back.generation_info["object_specs"] == spec_records(SPECS)
