"""Reading `vmsr dataset` folders: manifest + .npy shards, memory-mapped, checked up front.

A dataset folder (written by `vmsr dataset interact|walks`, contract in the project brief):
    manifest.json                       written last, lists the shards
    <shard>-frames.npy   u8  [n, L+1, H, W, 3]
    <shard>-poses.npy    f32 [n, L+1, 3]
    <shard>-camera.npy   f32 [n, 2]
    interact: <shard>-actions.npy u8 [n, L], <shard>-collided.npy u8 [n, L]
    walks:    <shard>-expert.npy  u8 [n, L], <shard>-moves.npy f32 [n, L, 2]
    videos (`vmsr label FOLDER`): frames and <shard>-origin.npy u32 [n, 2] only (no poses,
    camera or moves: nothing is known of a real video but its frames)

`open_dataset` checks every file's header against the manifest (shape, dtype, and that the
file is as long as its header says) before returning, so a missing, short or mismatched shard
is a clear `DatasetError` naming the file, never a crash halfway through training. Arrays are
opened with `mmap_mode="r"`: a run reads only the pages it samples.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

FORMAT = "vmsr-dataset"
VERSION = 1


class DatasetError(ValueError):
    """A dataset folder that does not match its manifest (or the model it is meant for)."""


def _arrays_for(kind: str, n: int, steps: int, h: int, w: int) -> dict[str, tuple[tuple[int, ...], np.dtype]]:
    if kind == "videos":
        return {
            "frames": ((n, steps + 1, h, w, 3), np.dtype(np.uint8)),
            "origin": ((n, 2), np.dtype("<u4")),
        }
    arrays = {
        "frames": ((n, steps + 1, h, w, 3), np.dtype(np.uint8)),
        "poses": ((n, steps + 1, 3), np.dtype(np.float32)),
        "camera": ((n, 2), np.dtype(np.float32)),
    }
    if kind == "interact":
        arrays["actions"] = ((n, steps), np.dtype(np.uint8))
        arrays["collided"] = ((n, steps), np.dtype(np.uint8))
    elif kind == "walks":
        arrays["expert"] = ((n, steps), np.dtype(np.uint8))
        arrays["moves"] = ((n, steps, 2), np.dtype(np.float32))
    return arrays


def _read_npy_header(path: Path) -> tuple[tuple[int, ...], np.dtype, bool, int]:
    """(shape, dtype, fortran_order, data offset) from a .npy header, without reading the data."""
    with open(path, "rb") as fh:
        try:
            version = np.lib.format.read_magic(fh)
            if version == (1, 0):
                shape, fortran, dtype = np.lib.format.read_array_header_1_0(fh)
            else:
                shape, fortran, dtype = np.lib.format.read_array_header_2_0(fh)
        except ValueError as e:
            raise DatasetError(f"{path}: not a readable .npy file ({e})") from e
        return tuple(shape), np.dtype(dtype), bool(fortran), fh.tell()


def open_npy_checked(path: Path, shape: tuple[int, ...], dtype: np.dtype) -> np.ndarray:
    """Memory-map `path` after checking its header and length against what the manifest implies."""
    if not path.is_file():
        raise DatasetError(f"{path}: missing (the manifest lists this shard)")
    found_shape, found_dtype, fortran, offset = _read_npy_header(path)
    if found_dtype != dtype:
        raise DatasetError(f"{path}: dtype {found_dtype}, expected {dtype}")
    if found_shape != shape:
        raise DatasetError(f"{path}: shape {list(found_shape)}, expected {list(shape)} from the manifest")
    if fortran:
        raise DatasetError(f"{path}: Fortran-ordered array, expected C order")
    need = offset + int(np.prod(shape, dtype=np.int64)) * dtype.itemsize
    have = os.path.getsize(path)
    if have < need:
        raise DatasetError(f"{path}: short file, {have} bytes but its header needs {need} (truncated shard?)")
    return np.load(path, mmap_mode="r")


@dataclass
class Shard:
    name: str
    episodes: int
    seed: int
    arrays: dict[str, np.ndarray]  # memory-mapped, keyed "frames", "poses", ...

    def __getitem__(self, key: str) -> np.ndarray:
        return self.arrays[key]


@dataclass
class Dataset:
    root: Path
    manifest: dict
    kind: str
    steps: int  # L: actions per episode (L+1 frames)
    height: int
    width: int
    shards: list[Shard]

    @property
    def episodes(self) -> int:
        return sum(s.episodes for s in self.shards)

    def concat(self, key: str) -> np.ndarray:
        """One array over all shards in manifest order (copies; use for the small arrays only)."""
        return np.concatenate([np.asarray(s[key]) for s in self.shards], axis=0)

    def episode_index(self) -> list[tuple[int, int]]:
        """(shard index, episode within shard) for every episode, in manifest order."""
        return [(i, e) for i, s in enumerate(self.shards) for e in range(s.episodes)]


def _field(manifest: dict, key: str, typ, where: Path):
    if key not in manifest:
        raise DatasetError(f"{where}: missing key {key!r}")
    value = manifest[key]
    if typ is int and isinstance(value, bool) or not isinstance(value, typ):
        raise DatasetError(f"{where}: key {key!r} is {value!r}, expected {typ.__name__}")
    return value


KINDS = ("interact", "walks", "videos")
# What trains f + π and α: simulated walks, or frames picked from real videos.
CLIP_KINDS = ("walks", "videos")


def open_dataset(
    root: str | os.PathLike,
    kind: str | tuple[str, ...] | None = None,
    image_size: tuple[int, int] | None = None,
) -> Dataset:
    """Open and fully check a dataset folder.

    kind: "interact", "walks" or "videos" (or a tuple of them) if the caller needs one; image_size: (H, W) of the model the
    data will train, so a size mismatch is refused here rather than deep inside a conv.
    """
    root = Path(root)
    mpath = root / "manifest.json"
    if not mpath.is_file():
        raise DatasetError(f"{mpath}: missing (is {root} a `vmsr dataset` folder, and did it finish?)")
    try:
        manifest = json.loads(mpath.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise DatasetError(f"{mpath}: not valid JSON ({e})") from e
    if not isinstance(manifest, dict):
        raise DatasetError(f"{mpath}: expected a JSON object")
    if manifest.get("format") != FORMAT:
        raise DatasetError(f"{mpath}: format {manifest.get('format')!r}, expected {FORMAT!r}")
    if manifest.get("version") != VERSION:
        raise DatasetError(f"{mpath}: version {manifest.get('version')!r}, expected {VERSION}")
    found_kind = _field(manifest, "kind", str, mpath)
    if found_kind not in KINDS:
        raise DatasetError(f"{mpath}: kind {found_kind!r}, expected one of {KINDS}")
    wanted = (kind,) if isinstance(kind, str) else kind
    if wanted is not None and found_kind not in wanted:
        raise DatasetError(f"{mpath}: kind {found_kind!r}, expected {' or '.join(map(repr, wanted))}")
    steps = _field(manifest, "steps", int, mpath)
    if steps < 1:
        raise DatasetError(f"{mpath}: steps {steps}, expected >= 1")
    image = _field(manifest, "image", dict, mpath)
    h = _field(image, "height", int, mpath)
    w = _field(image, "width", int, mpath)
    if image_size is not None and (h, w) != tuple(image_size):
        raise DatasetError(
            f"{mpath}: image {h}x{w} (HxW), but the model takes {image_size[0]}x{image_size[1]}"
        )
    total = _field(manifest, "episodes", int, mpath)
    listed = _field(manifest, "shards", list, mpath)
    if not listed:
        raise DatasetError(f"{mpath}: no shards listed")

    shards = []
    for j, entry in enumerate(listed):
        where = Path(f"{mpath} shards[{j}]")
        if not isinstance(entry, dict):
            raise DatasetError(f"{where}: expected an object")
        name = _field(entry, "name", str, where)
        if "/" in name or name.startswith("."):
            raise DatasetError(f"{where}: shard name {name!r} is not a plain file stem")
        n = _field(entry, "episodes", int, where)
        seed = _field(entry, "seed", int, where)
        arrays = {
            key: open_npy_checked(root / f"{name}-{key}.npy", shape, dtype)
            for key, (shape, dtype) in _arrays_for(found_kind, n, steps, h, w).items()
        }
        shards.append(Shard(name=name, episodes=n, seed=seed, arrays=arrays))
    if sum(s.episodes for s in shards) != total:
        raise DatasetError(
            f"{mpath}: episodes {total}, but the shards hold {sum(s.episodes for s in shards)}"
        )
    ds = Dataset(root, manifest, found_kind, steps, h, w, shards)
    _check_action_values(ds)
    return ds


def _check_action_values(ds: Dataset) -> None:
    """Action arrays must hold robot action indices (<= 3); cheap, they are tiny."""
    if ds.kind == "videos":
        return
    key = "actions" if ds.kind == "interact" else "expert"
    for s in ds.shards:
        a = np.asarray(s[key])
        if a.size and int(a.max()) > 3:
            raise DatasetError(f"{ds.root / (s.name + '-' + key + '.npy')}: action index {int(a.max())} > 3")


def dataset_fingerprint(ds: Dataset) -> dict:
    """What identifies a dataset for stage skipping: its manifest plus file sizes and mtimes."""
    files = {}
    for s in ds.shards:
        for key in s.arrays:
            p = ds.root / f"{s.name}-{key}.npy"
            st = p.stat()
            files[p.name] = [st.st_size, int(st.st_mtime_ns)]
    return {"manifest": ds.manifest, "files": files}


# ---------------------------------------------------------------- clips


@dataclass
class Clips:
    """Walk clips of length T (paper: T=10, stride 5), as indices into a walks dataset.

    ep[i], start[i]: episode (manifest order) and first step of clip i.
    actions[i]: the T pseudo-actions taken at frames start..start+T-1.
    prev[i]: the action before the clip (stay at an episode start); π sees it at the clip's
    first step only with clip_start_prev=episode (the default, stay, matches the runtime).
    """

    ep: np.ndarray  # int64 [C]
    start: np.ndarray  # int64 [C]
    actions: np.ndarray  # int64 [C, T]
    prev: np.ndarray  # int64 [C]


def slice_clips(labels: np.ndarray, length: int, stride: int) -> Clips:
    """All clips of `length` steps every `stride` steps from pseudo-labels [episodes, L]."""
    labels = np.asarray(labels)
    if labels.ndim != 2:
        raise DatasetError(f"pseudo-labels have shape {list(labels.shape)}, expected [episodes, L]")
    n, steps = labels.shape
    if length > steps:
        raise DatasetError(f"clip length {length} is longer than the walks' {steps} steps")
    starts = np.arange(0, steps - length + 1, stride, dtype=np.int64)
    ep = np.repeat(np.arange(n, dtype=np.int64), len(starts))
    start = np.tile(starts, n)
    offs = start[:, None] + np.arange(length)[None, :]
    actions = labels[ep[:, None], offs].astype(np.int64)
    prev = np.where(start > 0, labels[ep, np.maximum(start - 1, 0)], 0).astype(np.int64)
    return Clips(ep=ep, start=start, actions=actions, prev=prev)


class EpisodeFrames:
    """Random access to frames of a dataset by (global episode, step), across shards."""

    def __init__(self, ds: Dataset):
        self.ds = ds
        counts = np.array([s.episodes for s in ds.shards], dtype=np.int64)
        self.offsets = np.concatenate([[0], np.cumsum(counts)])

    def locate(self, ep: int) -> tuple[Shard, int]:
        j = int(np.searchsorted(self.offsets, ep, side="right") - 1)
        return self.ds.shards[j], int(ep - self.offsets[j])

    def window(self, ep: int, t: int, length: int) -> np.ndarray:
        """Frames t..t+length-1 of episode `ep`: u8 [length, H, W, 3] (a copy out of the mmap)."""
        shard, e = self.locate(ep)
        return np.array(shard["frames"][e, t : t + length])

    def batch(self, eps: np.ndarray, ts: np.ndarray, length: int) -> np.ndarray:
        """u8 [B, length, H, W, 3] for pairs (eps[b], ts[b])."""
        return np.stack([self.window(int(e), int(t), length) for e, t in zip(eps, ts)])
