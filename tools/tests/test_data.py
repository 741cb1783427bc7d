"""Dataset reading: memory-mapped, and every kind of bad folder refused up front by name."""

from __future__ import annotations

import json

import numpy as np
import pytest

from vmsr_train.data import DatasetError, EpisodeFrames, open_dataset, slice_clips
from vmsr_train.train_subroutines import load_labels


def test_arrays_are_memory_mapped(interact_small):
    ds = open_dataset(interact_small, kind="interact", image_size=(24, 32))
    assert ds.episodes == 5 and ds.steps == 6
    for shard in ds.shards:
        for key, arr in shard.arrays.items():
            assert isinstance(arr, np.memmap), key
            assert not arr.flags.writeable
    frames = EpisodeFrames(ds)
    # Episode 3 is the first episode of the second shard.
    np.testing.assert_array_equal(frames.window(3, 2, 2), np.load(interact_small / "shard-00001-frames.npy")[0, 2:4])


def _manifest(root):
    return json.loads((root / "manifest.json").read_text())


def _write_manifest(root, m):
    (root / "manifest.json").write_text(json.dumps(m))


def test_missing_shard_file_is_named(interact_small):
    (interact_small / "shard-00001-actions.npy").unlink()
    with pytest.raises(DatasetError, match=r"shard-00001-actions\.npy: missing"):
        open_dataset(interact_small)


def test_short_shard_is_refused(interact_small):
    p = interact_small / "shard-00000-frames.npy"
    data = p.read_bytes()
    p.write_bytes(data[: len(data) - 100])
    with pytest.raises(DatasetError, match=r"shard-00000-frames\.npy: short file, \d+ bytes but its header needs \d+"):
        open_dataset(interact_small)


def test_manifest_episode_count_must_match_shards(interact_small):
    m = _manifest(interact_small)
    m["shards"][0]["episodes"] = 4
    _write_manifest(interact_small, m)
    with pytest.raises(DatasetError, match=r"shard-00000-frames\.npy: shape \[3, 7, 24, 32, 3\], expected \[4, 7, 24, 32, 3\]"):
        open_dataset(interact_small)
    m["shards"][0]["episodes"] = 3
    m["episodes"] = 9
    _write_manifest(interact_small, m)
    with pytest.raises(DatasetError, match=r"episodes 9, but the shards hold 5"):
        open_dataset(interact_small)


def test_manifest_steps_and_image_must_match_shards(interact_small):
    m = _manifest(interact_small)
    m["steps"] = 7
    _write_manifest(interact_small, m)
    with pytest.raises(DatasetError, match=r"expected \[3, 8, 24, 32, 3\] from the manifest"):
        open_dataset(interact_small)
    m["steps"] = 6
    m["image"] = {"height": 60, "width": 80}
    _write_manifest(interact_small, m)
    with pytest.raises(DatasetError, match=r"shape \[3, 7, 24, 32, 3\], expected \[3, 7, 60, 80, 3\]"):
        open_dataset(interact_small)


def test_image_size_must_match_the_model(interact_small):
    with pytest.raises(DatasetError, match=r"manifest\.json: image 24x32 \(HxW\), but the model takes 60x80"):
        open_dataset(interact_small, image_size=(60, 80))


def test_wrong_kind_dtype_and_garbage_are_refused(interact_small, walks_small):
    with pytest.raises(DatasetError, match=r"kind 'interact', expected 'walks'"):
        open_dataset(interact_small, kind="walks")
    np.save(walks_small / "shard-00000-moves.npy", np.zeros((4, 20, 2), np.float64))
    with pytest.raises(DatasetError, match=r"shard-00000-moves\.npy: dtype float64, expected float32"):
        open_dataset(walks_small)
    (interact_small / "manifest.json").write_text("{ not json")
    with pytest.raises(DatasetError, match=r"manifest\.json: not valid JSON"):
        open_dataset(interact_small)
    (interact_small / "manifest.json").unlink()
    with pytest.raises(DatasetError, match=r"manifest\.json: missing"):
        open_dataset(interact_small)


def test_action_values_are_checked(interact_small):
    p = interact_small / "shard-00001-actions.npy"
    a = np.load(p)
    a[0, 0] = 7
    np.save(p, a)
    with pytest.raises(DatasetError, match=r"shard-00001-actions\.npy: action index 7 > 3"):
        open_dataset(interact_small)


def test_clips_length_stride_and_previous_action():
    labels = np.arange(2 * 40).reshape(2, 40) % 4
    clips = slice_clips(labels.astype(np.uint8), length=10, stride=5)
    assert len(clips.ep) == 2 * 7  # starts 0, 5, ..., 30
    assert clips.start[:7].tolist() == [0, 5, 10, 15, 20, 25, 30]
    i = 7 + 2  # episode 1, start 10
    assert clips.ep[i] == 1 and clips.start[i] == 10
    assert clips.actions[i].tolist() == labels[1, 10:20].tolist()
    assert clips.prev[i] == labels[1, 9]
    assert clips.prev[0] == 0  # stay at an episode start, as the runtime feeds it
    with pytest.raises(DatasetError, match="longer than the walks"):
        slice_clips(labels[:, :5], length=10, stride=5)


def test_labels_must_match_the_walks(tmp_path):
    p = tmp_path / "labels.npy"
    np.save(p, np.zeros((5, 20), np.uint8))
    with pytest.raises(DatasetError, match=r"labels\.npy: shape \[5, 20\], expected \[7, 20\]"):
        load_labels(str(p), 7, 20)
    np.save(p, np.zeros((7, 20), np.int64))
    with pytest.raises(DatasetError, match="dtype int64, expected uint8"):
        load_labels(str(p), 7, 20)
