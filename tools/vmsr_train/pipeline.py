"""The whole training pipeline in one command, from nothing to three checked ONNX models.

    cd tools && ../.venv/bin/python -m vmsr_train.pipeline --out ../runs/ship            # shipped CPU preset
    cd tools && python -m vmsr_train.pipeline --preset toy --out /tmp/toy                # seconds-scale smoke run
    cd tools && python -m vmsr_train.pipeline --preset fast --out ../runs/fast --z-prior alpha  # ~3.5 min ablation
    cd tools && python -m vmsr_train.pipeline --preset paper --nproc 4 --out ../runs/paper  # GPU, torchrun DDP
    add --ship ../models to copy the verified models and their note into the repository
    cd tools && python -m vmsr_train.pipeline --interact REC --videos VIDS --out ../runs/mine  # your own data

`--interact DIR` trains ψ on recorded interaction (a `vmsr dataset interact` or `vmsr record
interact` folder) instead of simulated, and `--interact-val DIR` scores it on a recording
made elsewhere (else on the `val` building's simulated interaction); `--videos DIR` takes the
walks from a folder of video files (`vmsr label DIR --frames RUN/walks`, picked with
`--video-every` or `--video-fps`, cropped from `--video-hfov`) instead of the simulator's
walker. The `val` building's simulated walks still measure the labels and α.

Stages, in order (each writes RUN/stamps/<stage>.json):
    build        cargo build --release (cargo itself decides whether anything changed)
    interact     vmsr dataset interact, train-inverse buildings      -> RUN/interact
    interact-val vmsr dataset interact, the val building             -> RUN/interact-val
    inverse      train ψ                                             -> RUN/checkpoints/psi.pt
    walks        vmsr dataset walks, train-video buildings           -> RUN/walks
    label        export ψ, then `vmsr label RUN/walks` (the shipped runtime labels)  -> RUN/labels.npy
    subroutines  train f + π jointly on clips (T=10, stride 3)       -> RUN/checkpoints/{f,pi}.pt (+ alpha-joint.pt)
    affordance   train α on every full clip's first frame, early-stopped -> RUN/checkpoints/alpha.pt
    heldout      walks in `val` (no stage trains on it), α's information about z there -> RUN/heldout.json
    export       ONNX with contract metadata, onnxruntime parity, `vmsr check-models`  -> RUN/models
    report       accuracies, z entropy, curves PNG, models/README.md note -> RUN/report.json

A stage is skipped when its stamp records the same key (its settings plus the keys of the
stages it reads, plus the code that runs it) and its outputs are still there with the sizes
and mtimes the stamp recorded; so a run that dies resumes at the stage that died, and a
changed setting re-runs exactly the stages downstream of it.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
import typing
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Literal

from tqdm import tqdm

TOOLS = Path(__file__).resolve().parents[1]
REPO = TOOLS.parent


@dataclass(frozen=True)
class Settings:
    """Every knob of a run. Presets below; any field can be overridden on the command line."""

    seed: int = 0
    width: int = 80
    height: int = 60
    # data (vmsr dataset)
    interact_starts: int = 1000
    interact_steps: int = 30
    val_starts: int = 100
    walk_clips: int = 5000
    walk_len: int = 40
    walk_approach: float = 0.0  # chance per move that a walker walks up to what is ahead, then turns away
    walk_recovery: float = 0.0  # chance per training walk that it starts facing an obstacle and turns away
    randomise: bool = False  # domain randomisation of the training data (looks, light, sensor, field of view)
    data_jobs: int = 2
    # ψ
    inverse_steps: int = 4000
    inverse_batch: int = 64
    inverse_augment: bool = False  # ψ's pairs mirrored, recoloured, turns reversed, shifted: for small recordings
    inverse_pitch_shift: int = 4  # with --inverse-augment: how far both frames may move up or down (pixels)
    # f + π
    subroutines: int = 4  # K
    clip_length: int = 10  # T
    clip_stride: int = 3
    hidden: int = 128
    subroutine_steps: int = 3000
    subroutine_batch: int = 32
    clip_start_prev: Literal["stay", "episode"] = "stay"  # π's a_prev at a clip start (the runtime: stay)
    encoder: Literal["positional", "pooled"] = "pooled"  # f over time: flattened, or max-pooled
    f_input: Literal["onehot", "probs"] = "onehot"  # f reads pseudo-labels or ψ's label-probs.npy
    z_prior: Literal["balance", "alpha", "none"] = "balance"  # batch z-entropy bonus, learned α prior, nothing
    entropy_bonus: float = 0.1  # z_prior=balance
    prior_weight: float = 0.05  # z_prior=alpha: weight on KL(q || α)
    free_bits: float = 0.0  # z_prior=alpha: KL clamped from below (nats)
    # α (steps at most: early stopping on held-out soft CE)
    affordance_steps: int = 5000
    affordance_batch: int = 64
    alpha_stride: int = 1  # train on clips starting every this many frames
    alpha_init: Literal["pi_trunk", "joint", "scratch"] = "pi_trunk"  # joint needs z_prior=alpha
    alpha_eval_every: int = 250
    alpha_patience: int = 3
    # what α knows about z on the `val` building, which no stage trains on
    heldout_walks: int = 300
    # nets and hardware
    backbone: str = "small"
    feature_size: int = 128
    lr: float = 1e-3
    threads: int = 2
    device: str = "auto"


PRESETS = {
    # Shipped models: sized to finish within 60 minutes on the 2-core dev machine (see README).
    "ship": Settings(),
    # End-to-end test: real simulator data, real training steps, real export; about a minute.
    "toy": Settings(
        interact_starts=8, interact_steps=10, val_starts=4, walk_clips=8, walk_len=20,
        inverse_steps=20, inverse_batch=16, subroutine_steps=10, subroutine_batch=8,
        affordance_steps=10, affordance_batch=16, hidden=32, feature_size=32, alpha_eval_every=5,
        heldout_walks=4,
    ),
    # Quick ablations of the f + π / α options on a third of ship's data: 3.4 minutes on the
    # 2-core dev machine (timed: ψ 50 s, f + π 110 s, α 19 s, data and labels 16 s).
    "fast": Settings(
        interact_starts=600, val_starts=60, walk_clips=1200, inverse_steps=2000, subroutine_steps=1000,
        affordance_steps=1000,
    ),
    # The paper's scale (45K interaction samples, 217K walks, ResNet-18 at 224 px): a GPU job.
    "paper": Settings(
        width=224, height=224, interact_starts=1500, interact_steps=30, val_starts=300,
        walk_clips=217_000, walk_len=40, data_jobs=16, inverse_steps=30_000,
        subroutine_steps=60_000, subroutine_batch=64, affordance_steps=20_000,
        hidden=256, backbone="resnet18", feature_size=512, threads=0,
    ),
}


# The heading of the shipped note's hand-written section, kept when new models are shipped.
ABLATIONS = "## Ablations and seeds"


class StageFailed(RuntimeError):
    pass


# ---------------------------------------------------------------- stamps


def _digest(obj) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()[:16]


def _code_digest(*modules: str) -> str:
    h = hashlib.sha256()
    for m in modules:
        h.update((TOOLS / "vmsr_train" / f"{m}.py").read_bytes())
    return h.hexdigest()[:16]


def _file_states(paths: list[Path]) -> dict[str, list[int]] | None:
    """Size and mtime of every file under `paths`; None if any path is missing."""
    states = {}
    for p in paths:
        if not p.exists():
            return None
        files = sorted(q for q in p.rglob("*") if q.is_file()) if p.is_dir() else [p]
        for q in files:
            st = q.stat()
            states[str(q)] = [st.st_size, st.st_mtime_ns]
    return states


class Run:
    """A run folder and its stage stamps."""

    def __init__(self, out: Path, settings: Settings, vmsr: Path, nproc: int, force: set[str]):
        self.out = out
        self.s = settings
        self.vmsr = vmsr
        self.nproc = nproc
        self.force = force
        self.keys: dict[str, str] = {}
        self.timings: dict[str, float] = {}
        (out / "stamps").mkdir(parents=True, exist_ok=True)

    def stage(self, name: str, settings: dict, upstream: list[str], outputs: list[Path], code: list[str], body) -> None:
        key = _digest({"settings": settings, "upstream": [self.keys[u] for u in upstream], "code": _code_digest(*code)})
        self.keys[name] = key
        stamp_path = self.out / "stamps" / f"{name}.json"
        if name not in self.force and stamp_path.is_file():
            stamp = json.loads(stamp_path.read_text())
            if stamp.get("key") == key and _file_states(outputs) == stamp.get("outputs"):
                print(f"== {name}: up to date, skipped (stamp {stamp_path})", flush=True)
                return
        stamp_path.unlink(missing_ok=True)
        print(f"== {name}", flush=True)
        t0 = time.perf_counter()
        body()
        elapsed = time.perf_counter() - t0
        self.timings[name] = elapsed
        states = _file_states(outputs)
        if states is None:
            missing = [str(p) for p in outputs if not p.exists()]
            raise StageFailed(f"stage {name} finished but did not write {missing}")
        stamp_path.write_text(json.dumps({"key": key, "settings": settings, "seconds": elapsed, "outputs": states}, indent=1))
        print(f"== {name}: done in {elapsed:.1f} s", flush=True)

    def sh(self, cmd: list[str], **kw) -> None:
        print("$ " + " ".join(str(c) for c in cmd), flush=True)
        r = subprocess.run([str(c) for c in cmd], **kw)
        if r.returncode != 0:
            raise StageFailed(f"command failed with exit status {r.returncode}: {' '.join(str(c) for c in cmd)}")

    def python_stage(self, module: str, args: list[str]) -> None:
        """A training stage as its own process; under torchrun when --nproc > 1 (DDP)."""
        env = dict(os.environ, PYTHONPATH=str(TOOLS) + os.pathsep + os.environ.get("PYTHONPATH", ""))
        if self.nproc > 1:
            cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", f"--nproc_per_node={self.nproc}",
                   "-m", f"vmsr_train.{module}", *args]
        else:
            cmd = [sys.executable, "-m", f"vmsr_train.{module}", *args]
        self.sh(cmd, env=env)


# ---------------------------------------------------------------- stages


def vmsr_version(vmsr: Path) -> str:
    r = subprocess.run([str(vmsr), "--version"], capture_output=True, text=True)
    return r.stdout.strip() if r.returncode == 0 else "unknown"


def fresh_dir(path: Path) -> None:
    """A dataset stage that is not up to date starts from an empty folder."""
    if path.exists():
        shutil.rmtree(path)


@dataclass(frozen=True)
class Sources:
    """Recorded data in place of the simulator's (None: simulate)."""

    interact: Path | None = None
    # Recorded interaction ψ is scored on (somewhere --interact did not drive): the simulated
    # `val` interaction draws another robot each episode, which a recording never shows.
    interact_val: Path | None = None
    videos: Path | None = None
    video_every: int | None = None
    video_fps: float | None = None
    video_hfov: float = 70.0

    def pick(self) -> list:
        """`vmsr label`'s frame-picking flags."""
        if self.video_every is not None:
            return ["--every", self.video_every]
        return ["--fps", self.video_fps if self.video_fps is not None else 3.0]


def _recorded(path: Path, kind: str, s: Settings, flag: str = "--interact") -> dict:
    """A recorded dataset checked now (shape, size, kind), and what identifies it for stamps."""
    from .data import DatasetError, dataset_fingerprint, open_dataset

    try:
        return dataset_fingerprint(open_dataset(path, kind=kind, image_size=(s.height, s.width)))
    except DatasetError as e:
        raise StageFailed(f"{flag} {path}: {e}") from e


def _videos_in(path: Path) -> dict:
    """The video files of a folder with their sizes and mtimes (what `vmsr label` reads)."""
    if not path.is_dir():
        raise StageFailed(f"--videos {path}: not a folder")
    found = {q.name: [q.stat().st_size, q.stat().st_mtime_ns] for q in sorted(path.iterdir())
             if q.suffix.lower() in (".mp4", ".mov", ".mkv", ".webm") and q.is_file()}
    if not found:
        raise StageFailed(f"--videos {path}: no video files (mp4, mov, mkv, webm) in it")
    return found


def run_pipeline(out: Path, s: Settings, vmsr: Path | None, nproc: int, force: set[str], ship: Path | None,
                 command_line: str, sources: Sources = Sources()) -> dict:
    if s.alpha_init == "joint" and s.z_prior != "alpha":
        raise StageFailed("--alpha-init joint starts α from the prior trained with --z-prior alpha; "
                          f"this run has --z-prior {s.z_prior}")
    out = out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    built = vmsr is None
    vmsr = (vmsr or REPO / "target" / "release" / "vmsr").resolve()
    run = Run(out, s, vmsr, nproc, force)
    ck = out / "checkpoints"
    image = ["--width", s.width, "--height", s.height]
    stages = tqdm(total=11, desc="pipeline", unit="stage", position=0, leave=True)

    if built:
        if shutil.which("cargo") is None and not vmsr.is_file():
            raise StageFailed("cargo is not on PATH and target/release/vmsr does not exist: cannot build the runtime")
        if shutil.which("cargo") is not None:
            print("== build", flush=True)
            run.sh(["cargo", "build", "--release", "--quiet", "--manifest-path", REPO / "Cargo.toml"])
    if not vmsr.is_file():
        raise StageFailed(f"{vmsr}: the vmsr binary is missing")
    run.keys["build"] = _digest(vmsr_version(vmsr))
    stages.update(1)

    interact, interact_val = out / "interact", out / "interact-val"
    # Training data only: the val building's data stays plain, so its figures compare across runs.
    randomise = ["--randomise"] if s.randomise else []
    if sources.interact is not None:
        interact = sources.interact.resolve()
        cfg = {"recorded": str(interact), "data": _recorded(interact, "interact", s)}
        run.stage("interact", cfg, [], [], [], lambda: None)
    else:
        cfg = {"starts": s.interact_starts, "steps": s.interact_steps, "seed": s.seed, "w": s.width, "h": s.height,
               **({"randomise": True} if s.randomise else {})}
        run.stage("interact", cfg, ["build"], [interact], [], lambda: (fresh_dir(interact), run.sh([
            vmsr, "dataset", "interact", "--split", "train-inverse", "--starts", s.interact_starts,
            "--steps", s.interact_steps, "--out", interact, "--seed", s.seed, "--jobs", s.data_jobs, *image,
            *randomise])))
    stages.update(1)
    if sources.interact_val is not None:
        interact_val = sources.interact_val.resolve()
        cfg = {"recorded": str(interact_val), "data": _recorded(interact_val, "interact", s, "--interact-val")}
        run.stage("interact-val", cfg, [], [], [], lambda: None)
    else:
        cfg = {"starts": s.val_starts, "steps": s.interact_steps, "seed": s.seed + 1, "w": s.width, "h": s.height}
        run.stage("interact-val", cfg, ["build"], [interact_val], [], lambda: (fresh_dir(interact_val), run.sh([
            vmsr, "dataset", "interact", "--split", "val", "--starts", s.val_starts,
            "--steps", s.interact_steps, "--out", interact_val, "--seed", s.seed + 1, "--jobs", s.data_jobs, *image])))
    stages.update(1)

    psi = ck / "psi.pt"
    cfg = {k: getattr(s, k) for k in ("inverse_steps", "inverse_batch", "lr", "seed", "backbone", "feature_size")}
    if s.inverse_augment:
        cfg["augment"] = True
        if s.inverse_pitch_shift != Settings.inverse_pitch_shift:
            cfg["pitch_shift"] = s.inverse_pitch_shift
    run.stage("inverse", cfg, ["interact", "interact-val"], [psi], ["train_inverse", "nets", "data"],
              lambda: run.python_stage("train_inverse", [
                  "--data", interact, "--val-data", interact_val, "--out", psi, "--steps", s.inverse_steps,
                  "--batch", s.inverse_batch, "--lr", s.lr, "--seed", s.seed, "--threads", s.threads,
                  "--backbone", s.backbone, "--feature-size", s.feature_size, "--device", s.device,
                  *(["--augment", "--pitch-shift", s.inverse_pitch_shift] if s.inverse_augment else [])]))
    stages.update(1)

    walks = out / "walks"
    approach = ["--approach-rate", s.walk_approach] if s.walk_approach else []
    # Training walks only: the held-out walks stay the plain walker's, so α's figure is comparable.
    recovery = ["--recovery-rate", s.walk_recovery] if s.walk_recovery else []
    cfg = {"clips": s.walk_clips, "len": s.walk_len, "seed": s.seed + 2, "w": s.width, "h": s.height,
           "approach": s.walk_approach, **({"recovery": s.walk_recovery} if s.walk_recovery else {}),
           **({"randomise": True} if s.randomise else {})}
    if sources.videos is not None:
        # The frames are picked when they are labelled (they need ψ): here only what is read.
        cfg = {"videos": str(sources.videos.resolve()), "files": _videos_in(sources.videos),
               "pick": [str(v) for v in sources.pick()], "hfov": sources.video_hfov, "len": s.walk_len}
        run.stage("walks", cfg, [], [], [], lambda: None)
    else:
        run.stage("walks", cfg, ["build"], [walks], [], lambda: (fresh_dir(walks), run.sh([
            vmsr, "dataset", "walks", "--split", "train-video", "--clips", s.walk_clips, "--len", s.walk_len,
            "--out", walks, "--seed", s.seed + 2, "--jobs", s.data_jobs, *approach, *recovery, *image,
            *randomise])))
    stages.update(1)

    labels, probs, psi_models = out / "labels.npy", out / "label-probs.npy", out / "psi-model"

    def label() -> None:
        from .checkpoints import load_checkpoint
        from .export import export_role
        from .nets import InverseModel

        net, spec, info = load_checkpoint(psi, InverseModel)
        export_role(net, "inverse", spec, psi_models / "inverse.onnx", info.get("producer"))
        if sources.videos is None:
            run.sh([vmsr, "label", walks, "--out", labels, "--probs", probs, "--models", psi_models])
        else:
            fresh_dir(walks)
            run.sh([vmsr, "label", sources.videos, "--out", labels, "--probs", probs, "--models", psi_models,
                    "--frames", walks, "--steps", s.walk_len, "--hfov", sources.video_hfov, *sources.pick()])

    run.stage("label", {}, ["inverse", "walks"], [labels, probs, walks], ["export"], label)
    stages.update(1)

    f_ck, pi_ck, joint_ck = ck / "f.pt", ck / "pi.pt", ck / "alpha-joint.pt"
    keys = ("subroutines", "clip_length", "clip_stride", "hidden", "subroutine_steps", "subroutine_batch",
            "clip_start_prev", "encoder", "f_input", "z_prior", "entropy_bonus", "prior_weight", "free_bits", "lr", "seed")
    run.stage("subroutines", {k: getattr(s, k) for k in keys}, ["label"],
              [f_ck, pi_ck] + ([joint_ck] if s.z_prior == "alpha" else []), ["train_subroutines", "nets", "data"],
              lambda: run.python_stage("train_subroutines", [
                  "--walks", walks, "--labels", labels, "--probs", probs, "--psi", psi, "--out-pi", pi_ck,
                  "--out-f", f_ck, "--out-alpha", joint_ck,
                  "--subroutines", s.subroutines, "--clip-length", s.clip_length, "--clip-stride", s.clip_stride,
                  "--hidden", s.hidden, "--steps", s.subroutine_steps, "--batch", s.subroutine_batch,
                  "--clip-start-prev", s.clip_start_prev, "--encoder", s.encoder, "--f-input", s.f_input,
                  "--z-prior", s.z_prior, "--entropy-bonus", s.entropy_bonus, "--prior-weight", s.prior_weight,
                  "--free-bits", s.free_bits, "--lr", s.lr, "--seed", s.seed, "--threads", s.threads,
                  "--device", s.device]))
    stages.update(1)

    alpha_ck = ck / "alpha.pt"
    keys = ("affordance_steps", "affordance_batch", "clip_stride", "alpha_stride", "alpha_init", "alpha_eval_every",
            "alpha_patience", "lr", "seed")
    run.stage("affordance", {k: getattr(s, k) for k in keys}, ["subroutines"], [alpha_ck],
              ["train_affordance", "nets", "data"],
              lambda: run.python_stage("train_affordance", [
                  "--walks", walks, "--labels", labels, "--f", f_ck, "--pi", pi_ck, "--alpha-joint", joint_ck,
                  "--probs", probs, "--out", alpha_ck, "--clip-stride", s.clip_stride, "--alpha-stride", s.alpha_stride,
                  "--alpha-init", s.alpha_init, "--steps", s.affordance_steps, "--batch", s.affordance_batch,
                  "--eval-every", s.alpha_eval_every, "--patience", s.alpha_patience,
                  "--lr", s.lr, "--seed", s.seed, "--threads", s.threads, "--device", s.device]))
    stages.update(1)

    walks_val, labels_val, probs_val = out / "walks-val", out / "labels-val.npy", out / "label-probs-val.npy"
    heldout_json = out / "heldout.json"

    def heldout() -> None:
        fresh_dir(walks_val)
        run.sh([vmsr, "dataset", "walks", "--split", "val", "--clips", s.heldout_walks, "--len", s.walk_len,
                "--out", walks_val, "--seed", s.seed + 3, "--jobs", s.data_jobs, "--quiet", *approach, *image])
        run.sh([vmsr, "label", walks_val, "--out", labels_val, "--probs", probs_val, "--models", psi_models])
        run.python_stage("heldout", ["--walks", walks_val, "--labels", labels_val, "--probs", probs_val,
                                     "--f", f_ck, "--alpha", alpha_ck, "--out", heldout_json,
                                     "--clip-stride", s.clip_stride, "--threads", s.threads])

    cfg = {"walks": s.heldout_walks, "len": s.walk_len, "seed": s.seed + 3, "stride": s.clip_stride,
           "approach": s.walk_approach}
    run.stage("heldout", cfg, ["label", "affordance"], [heldout_json], ["heldout", "train_affordance"], heldout)
    stages.update(1)

    models = out / "models"

    def export() -> None:
        from .checkpoints import load_trained
        from .data import open_dataset
        from .export import export_all

        net_psi, net_alpha, net_pi, spec, producer = load_trained(ck)
        # What the method learned from, as Table 1 counts it: ψ's interaction pairs, the clips' frames.
        pairs, clips = open_dataset(interact), open_dataset(walks)
        samples = {"interaction": pairs.episodes * pairs.steps, "video_frames": clips.episodes * (clips.steps + 1)}
        errs = export_all(net_psi, net_alpha, net_pi, spec, models, f"{command_line} | {producer}", samples)
        (out / "parity.json").write_text(json.dumps(errs, indent=1))
        r = subprocess.run([str(vmsr), "check-models", str(models), "--runs", "20"], capture_output=True, text=True)
        (out / "check-models.txt").write_text(r.stdout + r.stderr)
        print(r.stdout + r.stderr, flush=True)
        if r.returncode != 0:
            raise StageFailed(f"`vmsr check-models {models}` refused the exported models:\n{r.stdout}{r.stderr}")

    onnx_files = [models / name for name in ("inverse.onnx", "affordance.onnx", "subroutine.onnx")]
    run.stage("export", {}, ["inverse", "subroutines", "affordance"], [*onnx_files, out / "parity.json"], ["export", "nets"],
              export)
    stages.update(1)

    report_path = out / "report.json"

    def report() -> None:
        from .report import write_report

        write_report(out, s, command_line, run.timings, vmsr,
                     {"interact": str(sources.interact or ""), "interact_val": str(sources.interact_val or ""),
                      "videos": str(sources.videos or "")})

    run.stage("report", asdict(s), ["export", "label", "interact-val", "heldout"], [report_path], ["report"], report)
    stages.update(1)
    stages.close()

    if ship is not None:
        ship_models(models, ship.resolve())
        print(f"== shipped to {ship}", flush=True)
    return json.loads(report_path.read_text())


def ship_models(models: Path, ship: Path) -> None:
    """Copies the verified models, their note and curves into `ship`. The shipped note's
    hand-written "## Ablations and seeds" section (a record of many runs) is kept."""
    ship.mkdir(parents=True, exist_ok=True)
    old_note = ship / "README.md"
    kept = old_note.read_text().partition(ABLATIONS)[2] if old_note.is_file() else ""
    for name in ("inverse.onnx", "affordance.onnx", "subroutine.onnx", "README.md", "curves.png"):
        shutil.copy2(models / name, ship / name)
    if kept:
        with open(ship / "README.md", "a") as note:
            note.write("\n" + ABLATIONS + kept)


def _stop(signum, frame):
    """SIGTERM unwinds like Ctrl-C, so subprocess.run kills the running stage's process too."""
    raise KeyboardInterrupt(f"signal {signum}")


def main(argv: list[str] | None = None) -> None:
    signal.signal(signal.SIGTERM, _stop)
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", required=True, type=Path, help="run folder (data, checkpoints, stamps, models, report)")
    p.add_argument("--preset", default="ship", choices=sorted(PRESETS))
    p.add_argument("--vmsr", type=Path, help="use this vmsr binary instead of building target/release/vmsr")
    p.add_argument("--nproc", type=int, default=1, help="training processes per stage (torchrun DDP)")
    p.add_argument("--force", default="", help="comma-separated stages to re-run even if up to date")
    p.add_argument("--ship", type=Path, help="copy the verified models and their note here (e.g. ../models)")
    p.add_argument("--interact", type=Path, help="recorded interaction (a dataset folder) to train ψ on")
    p.add_argument("--interact-val", type=Path,
                   help="recorded interaction to score ψ on (somewhere --interact was not recorded)")
    p.add_argument("--videos", type=Path, help="a folder of video files to take the walks from")
    pick = p.add_mutually_exclusive_group()
    pick.add_argument("--video-every", type=int, help="with --videos: every N-th frame (30 fps: 10 is 3 a second)")
    pick.add_argument("--video-fps", type=float, help="with --videos: frames a second (default 3)")
    p.add_argument("--video-hfov", type=float, default=70.0, help="with --videos: their horizontal field of view, degrees")
    hints = typing.get_type_hints(Settings)
    for name, value in asdict(Settings()).items():
        flag = "--" + name.replace("_", "-")
        if isinstance(value, bool):
            p.add_argument(flag, action="store_true", default=None, help=f"switch on (ship: {value})")
            continue
        choices = typing.get_args(hints[name]) if typing.get_origin(hints[name]) is Literal else None
        p.add_argument(flag, type=type(value), choices=choices, default=None, help=f"override (ship: {value})")
    a = p.parse_args(argv)
    overrides = {k: v for k, v in vars(a).items() if k in Settings.__dataclass_fields__ and v is not None}
    s = replace(PRESETS[a.preset], **overrides)
    command_line = "python -m vmsr_train.pipeline " + " ".join(sys.argv[1:] if argv is None else argv)
    force = {x for x in a.force.split(",") if x}
    try:
        if a.videos is None and (a.video_every is not None or a.video_fps is not None):
            raise StageFailed("--video-every and --video-fps pick frames of --videos; no --videos was given")
        sources = Sources(a.interact, a.interact_val, a.videos, a.video_every, a.video_fps, a.video_hfov)
        r = run_pipeline(a.out, s, a.vmsr, a.nproc, force, a.ship, command_line, sources)
    except StageFailed as e:
        sys.exit(f"pipeline: {e}")
    print(json.dumps(r["summary"], indent=1))


if __name__ == "__main__":
    main()
