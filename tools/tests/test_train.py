"""Training stages on synthetic data: ψ really learns, f + π and α run and write checkpoints,
and a bad dataset stops a stage before its first step."""

from __future__ import annotations

import json

import numpy as np
import pytest

from synth import write_dataset
from vmsr_train.checkpoints import load_trained
from vmsr_train.data import DatasetError, open_dataset
from vmsr_train.export import export_all
from vmsr_train.train_affordance import AffordanceArgs
from vmsr_train.train_affordance import train as train_alpha
from vmsr_train.train_inverse import InverseArgs
from vmsr_train.train_inverse import train as train_psi
from vmsr_train.train_subroutines import SubroutineArgs
from vmsr_train.train_subroutines import train as train_pi


def test_inverse_learns_and_the_stages_chain(tmp_path):
    interact = write_dataset(tmp_path / "interact", shards=(20, 20), steps=10, h=24, w=32, seed=1)
    val = write_dataset(tmp_path / "val", shards=(10,), steps=10, h=24, w=32, seed=2)
    walks = write_dataset(tmp_path / "walks", kind="walks", shards=(8, 8), steps=20, h=24, w=32, seed=3)
    ck = tmp_path / "ck"
    r = train_psi(InverseArgs(data=str(interact), val_data=str(val), out=str(ck / "psi.pt"), steps=250, batch=32,
                              eval_every=125, feature_size=32, lr=2e-3))
    # Three balanced classes: chance is 1/3. The synthetic shifts are easy to see.
    assert r["val"]["accuracy"] > 0.7, r["val"]
    assert r["pairs_per_s"] > 0 and (ck / "psi.json").is_file()

    labels = tmp_path / "labels.npy"
    np.save(labels, open_dataset(walks).concat("expert"))
    r = train_pi(SubroutineArgs(walks=str(walks), labels=str(labels), psi=str(ck / "psi.pt"), out_pi=str(ck / "pi.pt"),
                                out_f=str(ck / "f.pt"), hidden=16, steps=8, batch=4, eval_every=4, val_fraction=0.2))
    assert r["clips_train"] + r["clips_val"] == 16 * 3
    assert 0.0 <= r["val"]["z_entropy"] <= r["val"]["z_entropy_max"] + 1e-9
    assert len(r["curve"]) == 8 and "val_acc" in r["curve"][3]
    r = train_alpha(AffordanceArgs(walks=str(walks), labels=str(labels), f=str(ck / "f.pt"), out=str(ck / "alpha.pt"),
                                   steps=5, batch=8, val_fraction=0.2))
    assert r["val"]["clips"] > 0
    psi, alpha, pi, spec, producer = load_trained(ck)
    assert (spec.image_height, spec.image_width, spec.hidden_size) == (24, 32, 16)
    assert "train_inverse seed=0" in producer and "train_subroutines" in producer
    errs = export_all(psi, alpha, pi, spec, tmp_path / "models", producer)
    assert all(e < 1e-4 for e in errs.values())
    curve = json.loads((ck / "pi.json").read_text())["curve"]
    assert curve[0]["step"] == 1


def test_short_shard_stops_training_before_the_first_step(tmp_path):
    interact = write_dataset(tmp_path / "interact", shards=(3, 3), steps=5, h=24, w=32)
    p = interact / "shard-00001-frames.npy"
    p.write_bytes(p.read_bytes()[:-10])
    with pytest.raises(DatasetError, match="shard-00001-frames.npy: short file"):
        train_psi(InverseArgs(data=str(interact), out=str(tmp_path / "psi.pt"), steps=1))
    assert not (tmp_path / "psi.pt").exists()


def test_walks_at_another_image_size_are_refused(tmp_path):
    interact = write_dataset(tmp_path / "interact", shards=(3,), steps=5, h=24, w=32)
    train_psi(InverseArgs(data=str(interact), out=str(tmp_path / "psi.pt"), steps=1, feature_size=8))
    walks = write_dataset(tmp_path / "walks", kind="walks", shards=(3,), steps=20, h=30, w=40)
    labels = tmp_path / "labels.npy"
    np.save(labels, np.zeros((3, 20), np.uint8))
    with pytest.raises(DatasetError, match=r"image 30x40 \(HxW\), but the model takes 24x32"):
        train_pi(SubroutineArgs(walks=str(walks), labels=str(labels), psi=str(tmp_path / "psi.pt"),
                                out_pi=str(tmp_path / "pi.pt"), out_f=str(tmp_path / "f.pt"), steps=1))
    assert not (tmp_path / "pi.pt").exists()


def test_a_recording_that_says_drop_collided_leaves_its_bumps_out_of_psi(tmp_path):
    """`vmsr record interact` marks bumped steps (a Create 2 backs off after a bump) and says
    `drop_collided`: ψ's pairs leave them out; a simulated dataset keeps its collided steps."""
    from vmsr_train.train_inverse import pair_index

    root = write_dataset(tmp_path / "rec", kind="interact", shards=(2, 1), steps=5, h=24, w=32, seed=3)
    collided = np.zeros((2, 5), np.uint8)
    collided[0, 1] = collided[1, 4] = 1
    np.save(root / "shard-00000-collided.npy", collided)
    assert len(pair_index(open_dataset(root))[0]) == 3 * 5, "kept without the setting"
    manifest = json.loads((root / "manifest.json").read_text())
    manifest["settings"] = {**manifest.get("settings", {}), "drop_collided": True}
    (root / "manifest.json").write_text(json.dumps(manifest))
    eps, ts, ys = pair_index(open_dataset(root))
    assert len(eps) == 3 * 5 - 2
    assert (0, 1) not in set(zip(eps.tolist(), ts.tolist())) and (1, 4) not in set(zip(eps.tolist(), ts.tolist()))
    assert (0, 0) in set(zip(eps.tolist(), ts.tolist()))
    # Scored on such a recording, ψ is reported on all its moves and on those it would train on.
    r = train_psi(InverseArgs(data=str(root), val_data=str(root), out=str(tmp_path / "psi.pt"), steps=2,
                              feature_size=8))
    assert r["val"]["n"] == 15 and r["val_usable"]["n"] == 13
    assert np.sum(r["val"]["confusion"]) == 15 and np.sum(r["val_usable"]["confusion"]) == 13


def test_augmented_pairs_mirror_with_their_turns_swapped_and_keep_both_frames_alike():
    import torch
    from vmsr_train.train_inverse import mirror_and_recolour

    rng = np.random.default_rng(0)
    a = torch.rand(64, 3, 6, 8)
    b = a.roll(1, -1)  # a shift to the right: one direction of turning
    y = torch.tensor([1, 2, 3, 0] * 16)
    a2, b2, y2 = mirror_and_recolour(a, b, y, rng)
    mirrored = ~torch.isclose(a2.sort(1).values, a.sort(1).values).all(dim=(1, 2, 3))
    assert 10 < int(mirrored.sum()) < 54
    for i in range(64):
        want = {1: 2, 2: 1}.get(int(y[i]), int(y[i])) if mirrored[i] else int(y[i])
        assert int(y2[i]) == want
        # The same channel order for both frames: b2 is still a2 shifted (mirrored: the other way).
        shift = -1 if mirrored[i] else 1
        assert torch.allclose(b2[i], a2[i].roll(shift, -1))


def test_reversed_turns_swap_their_frames_and_their_direction_and_forwards_stay():
    import torch
    from vmsr_train.train_inverse import reverse_turns

    rng = np.random.default_rng(1)
    a, b = torch.rand(64, 3, 6, 8), torch.rand(64, 3, 6, 8)
    y = torch.tensor([1, 2, 3, 0] * 16)
    a2, b2, y2 = reverse_turns(a, b, y, rng)
    swapped = torch.isclose(a2, b).all(dim=(1, 2, 3)) & torch.isclose(b2, a).all(dim=(1, 2, 3))
    assert 10 < int(swapped.sum()) < 22, "about half of the 32 turns"
    for i in range(64):
        if int(y[i]) in (0, 3):
            assert not swapped[i] and int(y2[i]) == int(y[i])
        else:
            assert int(y2[i]) == ({1: 2, 2: 1}[int(y[i])] if swapped[i] else int(y[i]))


def test_a_shifted_pair_moves_both_frames_alike_and_keeps_its_label():
    import torch
    from vmsr_train.train_inverse import SHIFT_PX, augment, shift_both

    rng = np.random.default_rng(2)
    a = torch.rand(16, 3, 12, 16)
    b = a.roll(1, -1)
    y = torch.tensor([1, 2, 3, 0] * 4)
    a2, b2, y2 = shift_both(a, b, y, rng)
    assert a2.shape == a.shape and torch.equal(y2, y)
    moved = 0
    for i in range(16):
        # Away from the repeated edges, b2 is still a2 shifted by one pixel.
        inner = slice(SHIFT_PX + 1, -SHIFT_PX - 1)
        assert torch.allclose(b2[i][..., inner, inner], a2[i].roll(1, -1)[..., inner, inner])
        moved += int(not torch.equal(a2[i], a[i]))
    assert moved > 8
    a3, b3, y3 = augment(a, b, y, rng)
    assert a3.shape == a.shape and b3.shape == b.shape and y3.shape == y.shape




def test_a_pitch_shift_moves_both_frames_alike_further_up_or_down():
    import torch
    import torch.nn.functional as F
    from vmsr_train.train_inverse import SHIFT_PX, shift_both

    rng = np.random.default_rng(4)
    a = torch.rand(32, 3, 40, 16)
    b = a.roll(1, -1)
    y = torch.tensor([1, 2, 3, 0] * 8)
    a2, b2, y2 = shift_both(a, b, y, rng, up_down=12)
    assert a2.shape == a.shape and torch.equal(y2, y)
    ap = F.pad(a, (SHIFT_PX, SHIFT_PX, 12, 12), mode="replicate")
    bp = F.pad(b, (SHIFT_PX, SHIFT_PX, 12, 12), mode="replicate")
    offsets = []
    for i in range(32):
        found = [(dy, dx) for dy in range(25) for dx in range(2 * SHIFT_PX + 1)
                 if torch.equal(a2[i], ap[i, :, dy : dy + 40, dx : dx + 16])]
        assert found, i
        dy, dx = found[0]
        assert torch.equal(b2[i], bp[i, :, dy : dy + 40, dx : dx + 16]), "the same offset for both frames"
        offsets.append(abs(dy - 12))
    assert max(offsets) > SHIFT_PX and max(offsets) <= 12
