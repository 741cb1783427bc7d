"""What a run learned: accuracies, pseudo-label quality, z usage, curves, and the models' note.

Written by the pipeline's last stage into RUN/report.json, RUN/models/curves.png and
RUN/models/README.md (the note shipped next to the models: exact command, seeds, data sizes,
measured accuracies and throughput).
"""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402

from .checkpoints import load_checkpoint  # noqa: E402
from .data import open_dataset  # noqa: E402
from .nets import ACTIONS, NUM_ACTIONS, InverseModel  # noqa: E402
from .train_inverse import evaluate as evaluate_inverse  # noqa: E402


def label_quality(labels: np.ndarray, expert: np.ndarray) -> dict:
    """Pseudo-labels (ψ through `vmsr label`) against the expert's true moves in robot actions."""
    confusion = np.zeros((NUM_ACTIONS, NUM_ACTIONS), dtype=np.int64)
    np.add.at(confusion, (expert.astype(np.int64).ravel(), labels.astype(np.int64).ravel()), 1)
    total = confusion.sum()
    return {
        "n": int(total),
        "accuracy": float(np.trace(confusion) / total) if total else None,
        "per_class": {
            ACTIONS[a]: float(confusion[a, a] / confusion[a].sum()) if confusion[a].sum() else None for a in (1, 2, 3)
        },
        "confusion": confusion.tolist(),
        "expert_fractions": (confusion.sum(1) / max(total, 1)).tolist(),
        "label_fractions": (confusion.sum(0) / max(total, 1)).tolist(),
    }


def plot_curves(out_png: Path, psi: dict, pi: dict, alpha: dict) -> None:
    fig, ax = plt.subplots(2, 2, figsize=(11, 7))

    def smooth(v, n=25):
        v = np.asarray(v, dtype=float)
        return np.convolve(v, np.ones(n) / n, mode="valid") if len(v) > n else v

    def series(curve, key):
        pts = [(p["step"], p[key]) for p in curve if key in p]
        return ([s for s, _ in pts], [v for _, v in pts])

    a = ax[0, 0]
    steps, loss = series(psi["curve"], "loss")
    a.plot(steps[: len(smooth(loss))], smooth(loss), label="train loss")
    a2 = a.twinx()
    s2, acc = series(psi["curve"], "val_acc")
    a2.plot(s2, acc, "o-", color="tab:green", label="val accuracy")
    a2.set_ylim(0, 1)
    a.set_title("ψ inverse model")
    a.set_xlabel("step")
    a.legend(loc="upper left")
    a2.legend(loc="upper right")

    a = ax[0, 1]
    steps, loss = series(pi["curve"], "loss")
    a.plot(steps[: len(smooth(loss))], smooth(loss), label="train CE")
    a2 = a.twinx()
    s2, acc = series(pi["curve"], "val_acc")
    a2.plot(s2, acc, "o-", color="tab:green", label="held-out action accuracy")
    a2.set_ylim(0, 1)
    a.set_title("f + π subroutines")
    a.set_xlabel("step")
    a.legend(loc="upper left")
    a2.legend(loc="upper right")

    a = ax[1, 0]
    steps, ent = series(pi["curve"], "batch_z_entropy")
    a.plot(steps[: len(smooth(ent))], smooth(ent), label="batch H(mean q(z))")
    s2, vent = series(pi["curve"], "val_z_entropy")
    a.plot(s2, vent, "o-", label="held-out H(usage of argmax z)")
    a.axhline(np.log(pi["spec"]["num_subroutines"]), color="gray", ls="--", label="log K")
    a.set_title("z usage entropy (nats)")
    a.set_xlabel("step")
    a.legend()

    a = ax[1, 1]
    steps, loss = series(alpha["curve"], "loss")
    a.plot(steps[: len(smooth(loss))], smooth(loss), label="train soft CE")
    a2 = a.twinx()
    s2, acc = series(alpha["curve"], "val_acc")
    a2.plot(s2, acc, "o-", color="tab:green", label="held-out agreement with f")
    a2.set_ylim(0, 1)
    a.set_title("α affordance model")
    a.set_xlabel("step")
    a.legend(loc="upper left")
    a2.legend(loc="upper right")

    fig.tight_layout()
    fig.savefig(out_png, dpi=90)
    plt.close(fig)


def write_report(run: Path, settings, command_line: str, timings: dict, vmsr: Path, sources: dict | None = None) -> dict:
    ck = run / "checkpoints"
    psi = json.loads((ck / "psi.json").read_text())
    pi = json.loads((ck / "pi.json").read_text())
    alpha = json.loads((ck / "alpha.json").read_text())
    heldout_path = run / "heldout.json"
    heldout = json.loads(heldout_path.read_text()) if heldout_path.is_file() else {}
    walks = open_dataset(run / "walks", kind=("walks", "videos"))
    labels = np.load(run / "labels.npy")
    # Real videos come without true moves: the labels are then judged on the `val` walks.
    judged = "walks" if walks.kind == "walks" else "walks-val"
    truth = walks if walks.kind == "walks" else open_dataset(run / "walks-val", kind="walks")
    quality = label_quality(labels if judged == "walks" else np.load(run / "labels-val.npy"), truth.concat("expert"))
    quality["judged_on"] = judged

    # The runtime labelled the walks; PyTorch ψ on the same pairs says whether the two agree.
    net, spec, _ = load_checkpoint(ck / "psi.pt", InverseModel)
    sample = evaluate_inverse(net, walks, labels, spec, torch.device("cpu"), limit=2000, seed=0, progress="ψ vs vmsr label")

    stage_seconds = {}
    for stamp in sorted((run / "stamps").glob("*.json")):
        stage_seconds[stamp.stem] = round(json.loads(stamp.read_text()).get("seconds", 0.0), 1)

    # A recorded val: the moves that did not bump, as ψ trains (`train_inverse.usable`).
    psi_val = psi.get("val_usable", psi.get("val", {}))
    summary = {
        "inverse_val_accuracy": psi_val.get("accuracy"),
        "inverse_val_per_class": psi_val.get("per_class"),
        "pseudo_label_accuracy_vs_expert": quality["accuracy"],
        "pseudo_label_per_class_vs_expert": quality["per_class"],
        "runtime_vs_pytorch_label_agreement": sample["accuracy"],
        "subroutine_action_accuracy": pi.get("val", {}).get("action_accuracy"),
        "subroutine_action_accuracy_random_z": pi.get("val", {}).get("action_accuracy_random_z"),
        "subroutine_per_class": pi.get("val", {}).get("per_class"),
        "z_entropy_nats": pi.get("train_z", {}).get("z_entropy"),
        "z_entropy_max_nats": pi.get("train_z", {}).get("z_entropy_max"),
        "z_usage": pi.get("train_z", {}).get("z_usage"),
        "z_clip_information_nats": pi.get("train_z", {}).get("diagnostics", {}).get("information_nats"),
        "z_max_q_mean": pi.get("train_z", {}).get("diagnostics", {}).get("max_q_mean"),
        "affordance_information_nats": alpha.get("val", {}).get("information_about_z"),
        "affordance_agreement": alpha.get("val", {}).get("accuracy"),
        "affordance_majority_baseline": alpha.get("val", {}).get("majority_baseline"),
        "affordance_heldout_building": heldout.get("building"),
        "affordance_heldout_information_nats": heldout.get("alpha", {}).get("information_about_z"),
        "affordance_heldout_agreement": heldout.get("alpha", {}).get("accuracy"),
        "affordance_heldout_majority_baseline": heldout.get("alpha", {}).get("majority_baseline"),
        "affordance_best_step": alpha.get("best_step"),
        "affordance_stopped_step": alpha.get("stopped_step"),
        "throughput": {
            "inverse_images_per_s": 2 * psi["pairs_per_s"],
            "subroutine_frames_per_s": pi["frames_per_s"],
            "affordance_images_per_s": alpha["images_per_s"],
        },
        "stage_seconds": stage_seconds,
        "data": {
            "interact_samples": psi["train_samples"],
            "interact_val_samples": psi_val.get("n"),
            "walk_episodes": walks.episodes,
            "walk_source": walks.kind,
            "walk_steps": walks.steps,
            "clips_train": pi["clips_train"],
            "clips_val": pi["clips_val"],
        },
    }
    report = {"command": command_line, "settings": asdict(settings), "summary": summary,
              "pseudo_labels": quality, "inverse": psi.get("val"), "subroutines": pi.get("val"),
              "affordance": alpha.get("val"), "heldout": heldout, "z_diagnostics": pi.get("train_z", {}).get("diagnostics"),
              "vmsr": str(vmsr), "sources": sources or {}}
    models = run / "models"
    plot_curves(models / "curves.png", psi, pi, alpha)
    (models / "README.md").write_text(model_note(report))
    (run / "report.json").write_text(json.dumps(report, indent=1))
    return report


def _pct(v) -> str:
    return "n/a" if v is None else f"{100 * v:.1f} %"


def model_note(r: dict) -> str:
    s, m = r["settings"], r["summary"]
    prior = {"balance": f"batch z-entropy bonus {s['entropy_bonus']}",
             "alpha": f"learned prior α, KL weight {s['prior_weight']}, free bits {s['free_bits']}",
             "none": "no z prior term"}[s["z_prior"]]
    pc = lambda d: ", ".join(f"{k} {_pct(v)}" for k, v in (d or {}).items())  # noqa: E731
    usage = ", ".join(f"{u:.2f}" for u in (m["z_usage"] or []))
    num = lambda v, fmt=".3f": "n/a" if v is None else format(v, fmt)  # noqa: E731
    info = m.get("affordance_information_nats") or {}
    held = m.get("affordance_heldout_information_nats") or {}
    per_z = (r.get("z_diagnostics") or {}).get("per_z") or []
    what_z = "; ".join(
        f"z {d['z']}: {d['clips']} clips, forward {_pct(d['forward_fraction'])}, "
        f"net turn {'n/a' if d['mean_net_turn_deg'] is None else format(d['mean_net_turn_deg'], '+.0f') + '°'}"
        for d in per_z) or "n/a"
    recorded = r.get("sources") or {}
    sources = {
        "interact": f"recorded, `{recorded['interact']}`" if recorded.get("interact")
        else f"train-inverse, {s['interact_starts']} starts x {s['interact_steps']} steps",
        "interact_val": f"recorded, `{recorded['interact_val']}`" if recorded.get("interact_val")
        else f"val building, {s['val_starts']} starts x {s['interact_steps']} steps",
        "psi_val": "recorded val interaction, moves that did not bump" if recorded.get("interact_val")
        else "val building, a robot drawn per episode (step, turn, camera)",
        "walks": f"frames of videos (`{recorded['videos']}`)" if recorded.get("videos") else "walks (train-video)",
    }
    return f"""# Shipped models

`inverse.onnx` (ψ), `affordance.onnx` (α), `subroutine.onnx` (π), written by the training
pipeline in `tools/` and checked against onnxruntime and `vmsr check-models`.
Each file carries its contract and provenance in its ONNX metadata (`vmsr.*`, `vmsr.producer`).

## How they were made

    cd tools && {r['command']}

Seed {s['seed']}; images {s['height']}x{s['width']} (HxW); backbone `{s['backbone']}`; K = {s['subroutines']}, T = {s['clip_length']}, GRU {s['hidden']}{'; training data randomised (looks, light, sensor, field of view: `--randomise`)' if s.get('randomise') else ''}.

| data | size |
|---|---|
| interaction ({sources['interact']}) | {m['data']['interact_samples']} samples |
| interaction, to score ψ on ({sources['interact_val']}) | {m['data'].get('interact_val_samples', 'n/a')} samples |
| {sources['walks']} | {m['data']['walk_episodes']} walks x {m['data']['walk_steps']} steps; {m['data']['clips_train']} train / {m['data']['clips_val']} held-out clips (T {s['clip_length']}, stride {s['clip_stride']}) |

Training: ψ {s['inverse_steps']} steps x batch {s['inverse_batch']}; f + π {s['subroutine_steps']} x {s['subroutine_batch']} clips
(hard Gumbel-softmax τ = 1, {prior}; f `{s['encoder']}` on `{s['f_input']}`; π's previous action at a clip start:
`{s['clip_start_prev']}`); α at most {s['affordance_steps']} x {s['affordance_batch']} on clips every {s['alpha_stride']} frames,
from `{s['alpha_init']}`, kept at step {m.get('affordance_best_step')} (held-out soft CE, stopped at {m.get('affordance_stopped_step')});
Adam lr {s['lr']}.

## What was measured

| measure | value |
|---|---|
| ψ accuracy, {sources['psi_val']} | {_pct(m['inverse_val_accuracy'])} ({pc(m['inverse_val_per_class'])}) |
| pseudo-labels (`vmsr label`) vs expert's true moves{'' if r['pseudo_labels'].get('judged_on', 'walks') == 'walks' else ', `val` walks'} | {_pct(m['pseudo_label_accuracy_vs_expert'])} ({pc(m['pseudo_label_per_class_vs_expert'])}) |
| `vmsr label` vs PyTorch ψ on the same pairs | {_pct(m['runtime_vs_pytorch_label_agreement'])} agreement |
| π action accuracy, held-out walks, z = argmax f | {_pct(m['subroutine_action_accuracy'])} ({pc(m['subroutine_per_class'])}) |
| same with a random z (how much z matters) | {_pct(m['subroutine_action_accuracy_random_z'])} |
| z usage entropy (train clips) | {m['z_entropy_nats'] or 0:.3f} of {m['z_entropy_max_nats'] or 0:.3f} nats; usage {usage} |
| α agreement with f's z, held-out clips | {_pct(m['affordance_agreement'])} (majority class {_pct(m['affordance_majority_baseline'])}) |
| I(z; clip), train clips (H of mean q minus mean H(q)) | {num(m.get('z_clip_information_nats'))} nats; mean per-clip max q {num(m.get('z_max_q_mean'))} |
| α's information about f's z, held-out clips (H(prior) minus α's cross-entropy) | {num(info.get('nats'))} nats [{num(info.get('lo'))}, {num(info.get('hi'))}] |
| same on the `{m.get('affordance_heldout_building')}` building, which no stage trained on | {num(held.get('nats'))} nats [{num(held.get('lo'))}, {num(held.get('hi'))}]; agreement {_pct(m.get('affordance_heldout_agreement'))} (majority {_pct(m.get('affordance_heldout_majority_baseline'))}) |
| what each z does (train clips, argmax q) | {what_z} |

Throughput on this machine (training step, 2 threads): ψ {m['throughput']['inverse_images_per_s']:.0f} images/s,
f + π {m['throughput']['subroutine_frames_per_s']:.0f} frames/s, α {m['throughput']['affordance_images_per_s']:.0f} images/s.
Stage wall times (s): {', '.join(f'{k} {v}' for k, v in m['stage_seconds'].items())}.

Curves: `curves.png`. Full numbers: the run's `report.json`.
"""
