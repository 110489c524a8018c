"""Checkpoints: safetensors weights + a torch.save'd side file of tensors and plain values, written atomically.

Layout under a run's checkpoint root::

    root/
      ckpt-000001000000/          one complete checkpoint (never modified once in place)
        model.safetensors         the policy's weights (+ metadata: id, backbone, state kind)
        trainer.pt                optimisers, schedulers, RNG states, counters, resolved config, extra
      latest.json                 {"dir": "ckpt-000001000000", ...}: the newest complete checkpoint
      best.json                   the best one by the validation metric (optional)

A checkpoint directory is written under a temporary name and renamed into place in one step
(``os.rename`` of a directory onto a fresh name is atomic on POSIX); pointer files are replaced with
``os.replace``. A write killed at any moment therefore leaves every pointer naming a complete
checkpoint; at worst a ``.tmp-*`` directory is left behind (ignored, and removed by the next save).
Both files carry the same random id, so a pair from two different saves is detected on load.

Loading never unpickles arbitrary objects: ``trainer.pt`` is read with ``torch.load(weights_only=True)``,
whose unpickler builds tensors, numbers, strings, None and dict/list/tuple/OrderedDict only and refuses
every other global (so a pickle whose ``__reduce__`` would run code is refused before anything runs).
We keep torch's format instead of moving to safetensors + JSON because the side file is exactly what
that unpickler holds -- optimiser/scheduler state dicts (tensors, floats, tuples such as Adam's betas),
Python's RNG state (a tuple of ints), arbitrary-size ints (PCG64 env RNG states) -- so it round-trips
with every type intact and resume stays bit-exact without a translation layer. The one object that is
not plain, NumPy's legacy RNG state array, is saved as a tensor since format 2; format-1 files (which
pickled it as an ``ndarray``) load through an explicit allow-list of the four NumPy globals that
rebuild a plain uint32 array (``ALLOWED_NUMPY_GLOBALS``), nothing else.

    path = save_checkpoint(root, model=policy, optimizers={"main": opt}, counters={"env_steps": n},
                           config=cfg, pointers=("latest",))
    ck = load_checkpoint(root, model=policy, optimizers={"main": opt})   # root: follows latest.json
    restore_rng_state(ck.rng)
"""

from __future__ import annotations

import json
import os
import pickle
import random
import re
import shutil
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import torch
from safetensors import safe_open
from safetensors.torch import save_file
from torch import Tensor, nn

FORMAT_VERSION = 2  # 2: NumPy's RNG state array saved as a tensor (1: as a pickled ndarray)
WEIGHTS_FILE = "model.safetensors"
TRAINER_FILE = "trainer.pt"
PREFIX = "ckpt-"


class CheckpointError(ValueError):
    """A checkpoint is missing, corrupt, or does not fit the model it is loaded into (names file and keys)."""


# ====================================================================== RNG states


def rng_state() -> dict[str, Any]:
    """Python, NumPy (global) and torch (CPU and every CUDA device) RNG states (tensors and plain values only)."""
    name, keys, pos, has_gauss, cached = np.random.get_state()
    numpy_state = (name, torch.from_numpy(keys.astype(np.int64)), pos, has_gauss, cached)  # uint32 -> int64, exact
    state = {"python": random.getstate(), "numpy": numpy_state, "torch": torch.get_rng_state()}
    if torch.cuda.is_available() and torch.cuda.is_initialized():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def restore_rng_state(state: Mapping[str, Any]) -> None:
    """Inverse of ``rng_state``."""
    if not state:
        return
    random.setstate(state["python"])
    name, keys, *rest = state["numpy"]
    if isinstance(keys, Tensor):  # format 2; format 1 stored the ndarray itself
        keys = keys.numpy().astype(np.uint32)
    np.random.set_state((name, keys, *rest))
    torch.set_rng_state(state["torch"])
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])


# ====================================================================== helpers


def _unwrap(model: nn.Module) -> nn.Module:
    """DistributedDataParallel / compiled wrappers -> the module whose keys we save."""
    while hasattr(model, "module") and isinstance(getattr(model, "module"), nn.Module):
        model = model.module
    return getattr(model, "_orig_mod", model)


def _weights(model: nn.Module | Mapping[str, Tensor]) -> dict[str, Tensor]:
    sd = model if isinstance(model, Mapping) else _unwrap(model).state_dict()
    out = {}
    for k, v in sd.items():
        if not isinstance(v, Tensor):
            raise CheckpointError(f"state_dict entry {k!r} is a {type(v).__name__}, not a tensor; safetensors holds tensors only")
        # clone: safetensors refuses tensors that share storage
        out[k] = v.detach().to("cpu").contiguous().clone()
    return out


def _model_meta(model) -> dict[str, str]:
    m = _unwrap(model) if isinstance(model, nn.Module) else None
    meta = {}
    if m is not None:
        bb = getattr(m, "backbone", None)
        if bb is not None:
            meta["backbone"] = str(getattr(bb, "name", type(bb).__name__))
            kind = getattr(bb, "state_kind", None)
            if isinstance(kind, str):
                meta["state_kind"] = kind
    return meta


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _write_json_atomic(path: Path, data: dict) -> None:
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}-{uuid.uuid4().hex[:8]}")
    with open(tmp, "w") as f:
        json.dump(data, f)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    _fsync_dir(path.parent)


def _to_plain(config) -> Any:
    if config is None:
        return None
    from lanav.config import to_dict  # the typed config's own dump

    return to_dict(config)


# ====================================================================== save


def save_checkpoint(
    root: str | os.PathLike,
    *,
    model: nn.Module | Mapping[str, Tensor],
    optimizers: Mapping[str, Any] | None = None,
    schedulers: Mapping[str, Any] | None = None,
    counters: Mapping[str, Any] | None = None,
    config: Any = None,
    extra: Mapping[str, Any] | None = None,
    name: str | None = None,
    pointers: tuple[str, ...] = ("latest",),
    keep_last: int | None = 2,
    save_rng: bool = True,
) -> Path:
    """Write one checkpoint under ``root`` and point ``pointers`` (e.g. "latest", "best") at it.

    Args:
        model: the policy (or a state dict); DDP wrappers are unwrapped.
        optimizers / schedulers: name -> object with ``state_dict()``.
        counters: env steps, updates, stage, ... (plain Python values).
        config: the resolved ``lanav.config.Config`` (or a plain dict).
        extra: tensors and plain values (numbers, strings, None, dicts, lists, tuples), e.g. env RNG
            states; anything else is refused here, since ``load_checkpoint`` would refuse to read it.
        name: the directory name (default ``ckpt-<env_steps or updates, 12 digits>``); a name already
            taken gets a ``-1``, ``-2`` ... suffix, so a finished checkpoint is never overwritten.
        keep_last: prune older ``ckpt-*`` directories beyond this many (those a pointer names are kept);
            None keeps all.
    Returns the checkpoint directory.
    """
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    counters = dict(counters or {})
    if name is None:
        step = counters.get("env_steps", counters.get("updates", counters.get("step")))
        name = f"{PREFIX}{int(step):012d}" if step is not None else f"{PREFIX}{uuid.uuid4().hex[:12]}"
    if "/" in name or name.startswith("."):
        raise ValueError(f"checkpoint name must be a plain directory name, got {name!r}")
    final, i = root / name, 0
    while final.exists():
        i += 1
        final = root / f"{name}-{i}"

    ck_id = uuid.uuid4().hex
    weights = _weights(model)
    meta = {"checkpoint_id": ck_id, "format": str(FORMAT_VERSION), **_model_meta(model)}
    side = {
        "format": FORMAT_VERSION,
        "checkpoint_id": ck_id,
        "optimizers": {k: v.state_dict() for k, v in (optimizers or {}).items()},
        "schedulers": {k: v.state_dict() for k, v in (schedulers or {}).items()},
        "counters": counters,
        "config": config if isinstance(config, dict) or config is None else _to_plain(config),
        "rng": rng_state() if save_rng else None,
        "extra": dict(extra or {}),
        "model_meta": meta,
    }
    _check_plain(side, "trainer state")

    tmp = root / f".tmp-{final.name}-{os.getpid()}-{uuid.uuid4().hex[:8]}"
    tmp.mkdir()
    try:
        save_file(weights, str(tmp / WEIGHTS_FILE), metadata=meta)
        torch.save(side, tmp / TRAINER_FILE)
        for f in (WEIGHTS_FILE, TRAINER_FILE):
            with open(tmp / f, "rb") as fh:
                os.fsync(fh.fileno())
        _fsync_dir(tmp)
        os.rename(tmp, final)  # atomic: ``final`` does not exist
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    _fsync_dir(root)
    for p in pointers:
        _write_json_atomic(root / f"{p}.json", {"dir": final.name, "checkpoint_id": ck_id, "counters": _jsonable(counters)})
    if keep_last is not None:
        prune(root, keep_last)
    return final


_PLAIN_SCALARS = (int, float, str, bool, bytes, type(None))


def _check_plain(x: Any, where: str) -> None:
    """TypeError naming the entry unless ``x`` is built of what ``torch.load(weights_only=True)`` reads back."""
    if isinstance(x, (Tensor, torch.dtype, torch.device, torch.Size)) or type(x) in _PLAIN_SCALARS:
        return  # exact types: a NumPy float64 is a float but pickles as a NumPy global
    if isinstance(x, Mapping):
        for k, v in x.items():
            _check_plain(k, where)
            _check_plain(v, f"{where}[{k!r}]")
    elif isinstance(x, (list, tuple, set)):
        for i, v in enumerate(x):
            _check_plain(v, f"{where}[{i}]")
    else:
        raise TypeError(f"{where} is a {type(x).__module__}.{type(x).__qualname__}; a checkpoint holds tensors and "
                        "plain values (numbers, strings, None, dict/list/tuple) only, so it can be loaded without "
                        "unpickling objects")


def _jsonable(d: Mapping[str, Any]) -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, (int, float, str, bool)) or v is None:
            out[k] = v
    return out


def pointed_dirs(root: Path) -> set[str]:
    """Names of the checkpoint directories that some ``*.json`` pointer in ``root`` names."""
    names = set()
    for p in root.glob("*.json"):
        try:
            names.add(json.loads(p.read_text())["dir"])
        except (OSError, ValueError, KeyError, TypeError):
            continue
    return names


def prune(root: str | os.PathLike, keep_last: int) -> list[Path]:
    """Remove old checkpoint dirs beyond the newest ``keep_last`` (pointed-to ones stay) and stale temp dirs."""
    root = Path(root)
    keep = pointed_dirs(root)
    dirs = sorted((d for d in root.iterdir() if d.is_dir() and d.name.startswith(PREFIX)), key=lambda d: d.stat().st_mtime_ns)
    removed = []
    for d in dirs[: max(0, len(dirs) - keep_last)]:
        if d.name not in keep:
            shutil.rmtree(d, ignore_errors=True)
            removed.append(d)
    for d in root.glob(".tmp-*"):
        # ".tmp-<name>-<pid>-<hex>": left by a killed save of another process (this one's finished)
        parts = d.name.split("-")
        if d.is_dir() and len(parts) >= 3 and parts[-2] != str(os.getpid()):
            shutil.rmtree(d, ignore_errors=True)
    return removed


# ====================================================================== load


@dataclass
class LoadedCheckpoint:
    path: Path                               # the checkpoint directory
    weights: dict[str, Tensor]
    optimizers: dict[str, Any] = field(default_factory=dict)
    schedulers: dict[str, Any] = field(default_factory=dict)
    counters: dict[str, Any] = field(default_factory=dict)
    config: Any = None                       # the resolved config as a plain dict
    rng: Any = None
    extra: dict[str, Any] = field(default_factory=dict)
    meta: dict[str, str] = field(default_factory=dict)


def resolve_checkpoint(path: str | os.PathLike, pointer: str = "latest") -> Path:
    """A checkpoint directory, a root with ``<pointer>.json``, a run directory (its ``checkpoints/`` root, as
    ``lanav train --out`` writes it) or a pointer file -> the checkpoint directory."""
    p = Path(path)
    if p.is_file() and p.suffix == ".json":
        ptr = p
    elif p.is_dir() and (p / WEIGHTS_FILE).is_file():
        return p
    elif p.is_dir() and (p / f"{pointer}.json").is_file():
        ptr = p / f"{pointer}.json"
    elif p.is_dir() and (p / "checkpoints" / f"{pointer}.json").is_file():
        ptr = p / "checkpoints" / f"{pointer}.json"
    elif p.is_dir():
        raise FileNotFoundError(f"{str(p)!r} is neither a checkpoint directory (no {WEIGHTS_FILE}), a checkpoint root "
                                f"(no {pointer}.json) nor a run directory (no checkpoints/{pointer}.json)")
    else:
        raise FileNotFoundError(f"checkpoint {str(p)!r} does not exist")
    try:
        target = ptr.parent / json.loads(ptr.read_text())["dir"]
    except (ValueError, KeyError, TypeError) as e:
        raise CheckpointError(f"checkpoint pointer {str(ptr)!r} is unreadable: {e}") from e
    if not (target / WEIGHTS_FILE).is_file():
        raise FileNotFoundError(f"checkpoint pointer {str(ptr)!r} names {str(target)!r}, which has no {WEIGHTS_FILE}")
    return target


def load_checkpoint(
    path: str | os.PathLike,
    model: nn.Module | None = None,
    optimizers: Mapping[str, Any] | None = None,
    schedulers: Mapping[str, Any] | None = None,
    *,
    pointer: str = "latest",
    strict: bool = True,
    restore_rng: bool = False,
    map_location="cpu",
) -> LoadedCheckpoint:
    """Read a checkpoint (see ``resolve_checkpoint``) and load it into what is given.

    Raises ``CheckpointError`` naming the file and the keys when the weights do not fit ``model`` (another
    backbone, other dims), when an optimiser / scheduler named in the call is missing from the file, or when
    the two files come from different saves.
    """
    d = resolve_checkpoint(path, pointer)
    wfile, tfile = d / WEIGHTS_FILE, d / TRAINER_FILE
    try:
        with safe_open(str(wfile), framework="pt", device=str(map_location)) as f:
            meta = dict(f.metadata() or {})
            weights = {k: f.get_tensor(k) for k in f.keys()}
    except Exception as e:
        raise CheckpointError(f"cannot read weights {str(wfile)!r}: {type(e).__name__}: {e}") from e
    if not tfile.is_file():
        raise CheckpointError(f"checkpoint {str(d)!r} has weights but no {TRAINER_FILE}")
    side = _load_side(tfile, map_location)
    if side.get("checkpoint_id") != meta.get("checkpoint_id"):
        raise CheckpointError(f"{str(wfile)!r} and {str(tfile)!r} come from different saves (ids differ)")

    ck = LoadedCheckpoint(d, weights, side.get("optimizers", {}), side.get("schedulers", {}), side.get("counters", {}),
                          side.get("config"), side.get("rng"), side.get("extra", {}), meta)
    if model is not None:
        load_weights(model, ck, strict=strict)
    for kind, given, saved in (("optimizer", optimizers, ck.optimizers), ("scheduler", schedulers, ck.schedulers)):
        for k, obj in (given or {}).items():
            if k not in saved:
                raise CheckpointError(f"{str(tfile)!r} has no {kind} {k!r} (it has {sorted(saved)})")
            try:
                obj.load_state_dict(saved[k])
            except (ValueError, KeyError, RuntimeError) as e:
                raise CheckpointError(f"{str(tfile)!r}: {kind} {k!r} does not fit: {e}") from e
    if restore_rng:
        restore_rng_state(ck.rng)
    return ck


# Format 1 pickled NumPy's RNG state as an ndarray; these rebuild a plain uint32 array and nothing else
# (an object-dtype array would need its objects' globals too, which stay refused).
# NumPy 2 names the module numpy._core.multiarray, NumPy 1.x numpy.core.multiarray (habitat-lab pins NumPy < 2).
_multiarray = getattr(getattr(np, "_core", None), "multiarray", None) or np.core.multiarray
ALLOWED_NUMPY_GLOBALS = (_multiarray._reconstruct, np.ndarray, np.dtype, np.dtypes.UInt32DType)


def _load_side(tfile: Path, map_location) -> dict:
    """``trainer.pt`` through torch's restricted unpickler; a file that needs any other global is refused."""
    try:
        with torch.serialization.safe_globals(list(ALLOWED_NUMPY_GLOBALS)):
            side = torch.load(tfile, map_location=map_location, weights_only=True)
    except pickle.UnpicklingError as e:
        found = re.search(r"GLOBAL (\S+)", str(e))
        first = f"it needs the global {found.group(1)}" if found else str(e).strip().splitlines()[-1]
        raise CheckpointError(
            f"refusing to load trainer state {str(tfile)!r}: it holds a Python object that is not a tensor or a "
            f"plain value, and loading it could run code ({first}). LANav checkpoints never hold one; if you "
            "trust the file, load it yourself with torch.load(weights_only=False) and re-save it") from e
    except Exception as e:
        raise CheckpointError(f"cannot read trainer state {str(tfile)!r}: {type(e).__name__}: {e}") from e
    if not isinstance(side, dict):
        raise CheckpointError(f"trainer state {str(tfile)!r} holds a {type(side).__name__}, expected a dict")
    if side.get("format") not in (1, FORMAT_VERSION):
        raise CheckpointError(f"trainer state {str(tfile)!r} has format {side.get('format')!r}; "
                              f"this version reads formats 1 and {FORMAT_VERSION}")
    return side


def check_weights(model: nn.Module, ck: LoadedCheckpoint, strict: bool = True) -> None:
    """CheckpointError naming the file and the mismatching keys unless ``ck``'s weights fit ``model``."""
    m = _unwrap(model)
    wfile = ck.path / WEIGHTS_FILE
    mine = _model_meta(m)

    def differs(key: str) -> bool:
        return key in mine and key in ck.meta and mine[key] != ck.meta[key]

    if differs("backbone"):
        raise CheckpointError(f"{str(wfile)!r} holds a policy with backbone {ck.meta['backbone']!r}, "
                              f"but the model has backbone {mine['backbone']!r}")
    expected = m.state_dict()
    missing = sorted(set(expected) - set(ck.weights))
    unexpected = sorted(set(ck.weights) - set(expected))
    shapes = sorted(
        f"{k}: checkpoint {list(ck.weights[k].shape)} vs model {list(expected[k].shape)}"
        for k in set(expected) & set(ck.weights)
        if tuple(expected[k].shape) != tuple(ck.weights[k].shape)
    )

    def few(xs: list[str]) -> str:
        return ", ".join(xs[:8]) + (f", ... ({len(xs)} in all)" if len(xs) > 8 else "")

    problems = []
    if shapes:
        problems.append(f"shape mismatch in {few(shapes)}")
    if strict and missing:
        problems.append(f"missing keys {few(missing)}")
    if strict and unexpected:
        problems.append(f"unexpected keys {few(unexpected)}")
    if problems:
        raise CheckpointError(f"{str(wfile)!r} does not fit the model: " + "; ".join(problems))
    if differs("state_kind"):  # same tensors, other structure (e.g. heads, window): would load but mean something else
        raise CheckpointError(f"{str(wfile)!r} holds a backbone of kind {ck.meta['state_kind']!r}, "
                              f"but the model's is {mine['state_kind']!r}")


def load_weights(model: nn.Module, ck: LoadedCheckpoint, strict: bool = True) -> None:
    check_weights(model, ck, strict)
    _unwrap(model).load_state_dict(ck.weights, strict=strict)
