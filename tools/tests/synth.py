"""Synthetic datasets in the exact `vmsr dataset` format, for fast unit tests.

Frames are windows onto a per-episode random panorama: left/right turns shift the window
sideways and forward shifts it down, so ψ has a real (if easy) signal to learn.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

SHIFT = {1: (0, -6), 2: (0, 6), 3: (3, 0)}  # action -> (rows, cols) window shift


def _episode(rng, actions, h, w):
    pano = rng.integers(0, 256, size=(h * 4, w * 4, 3), dtype=np.uint8)
    pano = np.repeat(np.repeat(pano[::4, ::4], 4, 0), 4, 1)  # 4x4 blocks: shifts are visible
    r, c = h, w
    frames = [pano[r : r + h, c : c + w]]
    for a in actions:
        dr, dc = SHIFT[int(a)]
        r, c = (r + dr) % (3 * h), (c + dc) % (3 * w)
        frames.append(pano[r : r + h, c : c + w])
    return np.stack(frames)


def write_dataset(root, kind="interact", shards=(3, 2), steps=12, h=60, w=80, seed=0, split="toy"):
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    entries = []
    for j, n in enumerate(shards):
        name = f"shard-{j:05d}"
        acts = rng.integers(1, 4, size=(n, steps)).astype(np.uint8)
        frames = np.stack([_episode(rng, a, h, w) for a in acts])
        arrays = {
            "frames": frames,
            "poses": rng.normal(size=(n, steps + 1, 3)).astype(np.float32),
            "camera": np.tile(np.array([1.2, -15.0], np.float32), (n, 1)),
        }
        if kind == "interact":
            arrays["actions"] = acts
            arrays["collided"] = np.zeros((n, steps), np.uint8)
        else:
            arrays["expert"] = acts
            arrays["moves"] = rng.normal(size=(n, steps, 2)).astype(np.float32)
        for key, arr in arrays.items():
            np.save(root / f"{name}-{key}.npy", arr)
        entries.append({"name": name, "episodes": n, "seed": seed * 100 + j})
    manifest = {
        "format": "vmsr-dataset", "version": 1, "kind": kind, "split": split, "buildings": ["synthetic"],
        "seed": seed, "image": {"height": h, "width": w}, "steps": steps, "episodes": sum(shards),
        "shards": entries, "settings": {"synthetic": True}, "software": "tests/synth.py",
    }
    (root / "manifest.json").write_text(json.dumps(manifest))
    return root
