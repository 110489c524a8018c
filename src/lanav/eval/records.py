"""Per-episode evaluation records and their append-only JSONL files (the unit of resumable evaluation).

One record per finished episode. An evaluation appends a record the moment its episode ends, so an
interrupted run loses at most the episodes that were in flight; on restart ``read_records`` returns the
finished ones and the runner skips their ids. A torn last line (the process was killed mid-write) is
dropped and counted, never silently: the count is returned and the runner reports it.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Iterable


@dataclass
class EpisodeRecord:
    """The metrics of one finished episode (habitat's definitions; see lanav.sim.metrics).

    success is 0/1; spl, soft_spl in [0, 1]; distances in metres; geodesic_distance is d0, the
    geodesic distance from the start to the nearest goal view point at reset (what the distance bins use).
    """

    episode_id: str
    split: str
    scene_id: str = ""
    object_category: str = ""
    success: float = 0.0
    spl: float = 0.0
    soft_spl: float = 0.0
    distance_to_goal: float = math.nan
    num_steps: int = 0
    geodesic_distance: float = math.nan
    path_length: float = math.nan
    collisions: int = 0

    @property
    def key(self) -> tuple[str, str, str]:
        """Unique id of the episode across splits (OVON's ids are only unique within a scene file)."""
        return (self.split, self.scene_id, self.episode_id)

    def to_json(self) -> dict:
        d = asdict(self)
        # JSON has no NaN: write null, read back as NaN
        return {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in d.items()}

    @staticmethod
    def from_json(d: dict, where: str = "") -> "EpisodeRecord":
        names = {f.name for f in fields(EpisodeRecord)}
        missing = {"episode_id", "split"} - set(d)
        if missing:
            raise ValueError(f"episode record{where} lacks fields {sorted(missing)}; got keys {sorted(d)}")
        unknown = set(d) - names
        if unknown:
            raise ValueError(f"episode record{where} has unknown fields {sorted(unknown)}; known: {sorted(names)}")
        kw = {}
        for f in fields(EpisodeRecord):
            if f.name not in d:
                continue
            v = d[f.name]
            if v is None:
                v = math.nan
            kw[f.name] = str(v) if f.name in ("episode_id", "split", "scene_id", "object_category") else v
        return EpisodeRecord(**kw)


def append_record(path: str | Path, record: EpisodeRecord) -> None:
    """Append one record as one line and flush it to disk (so a kill loses nothing finished)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a", encoding="utf-8") as f:
        f.write(json.dumps(record.to_json(), sort_keys=True) + "\n")
        f.flush()
        os.fsync(f.fileno())


def write_records(path: str | Path, records: Iterable[EpisodeRecord]) -> None:
    """Write records to a fresh file atomically (temp file + rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    with open(tmp, "w", encoding="utf-8") as f:
        for r in records:
            f.write(json.dumps(r.to_json(), sort_keys=True) + "\n")
    os.replace(tmp, path)


def read_records(path: str | Path) -> tuple[list[EpisodeRecord], int]:
    """Records of a JSONL file and the number of torn lines dropped (only a last, unterminated line may be torn).

    A malformed line elsewhere is corruption, not an interruption: ValueError naming file and line.
    Duplicate episode keys keep the first record (a resumed run never writes one twice; a duplicate means
    two runs appended to one file) and are counted as dropped too.
    """
    path = Path(path)
    if not path.exists():
        return [], 0
    text = path.read_text(encoding="utf-8")
    lines = text.split("\n")
    out: list[EpisodeRecord] = []
    seen: set[tuple[str, str, str]] = set()
    dropped = 0
    for i, line in enumerate(lines):
        if not line.strip():
            continue
        last = i == len(lines) - 1  # no trailing newline: the write was cut off
        try:
            d = json.loads(line)
        except json.JSONDecodeError as e:
            if last:
                dropped += 1
                continue
            raise ValueError(f"{path}:{i + 1}: not a JSON record ({e})") from None
        rec = EpisodeRecord.from_json(d, where=f" at {path}:{i + 1}")
        if rec.key in seen:
            dropped += 1
            continue
        seen.add(rec.key)
        out.append(rec)
    return out, dropped
