"""The stateful CNN-DNCP against its frame twin, closed loop: trained on its own drives, scored
at other frame rates, with irregular frames and under camera noise.

    python -m recordings.experiments.stateful_closed_loop --work DIR [--twin models/pretrained/cnn_dncp_v2_frame.pt]
        [--seeds 0 1] [--rounds 1] [--drive-frames 400] [--eval-frames 400] [--epochs 20]
        [--kinds stateful control] [--camera-noise KIND:X] [--min-tau S] [--conditions ...] [--models ...]

Three models share one CNN trunk, the frame twin's (by default models/pretrained/cnn_dncp_v2_frame.pt,
the shipped default of issue 21):

- ``twin``: the frame twin itself, every frame from the zero state;
- ``stateful``: its NCPs retrained over the frozen trunk as recurrent networks (models.train_ncps:
  runs of --seq-len x --carry frames, the state carried, the real dt), on the recordings' centre
  camera and on drives made closed loop in the recorded world (recordings.dagger: the views the
  model meets, the simulated dt, return-to-path labels). Round 0 trains on the twin's drives;
  each later round adds the stateful model's own drives (its state kept) and fine-tunes;
- ``control``: the same training, the same runs and steps, every frame from the zero state
  (and, in later rounds, its own drives).

With --camera-noise the NCP stage also trains on the centre camera perturbed so (a share of its
runs; bidil-train --camera-noise), clean labels. With --min-tau every LTC neuron keeps a leak
time constant of at least S seconds (bidil-train --min-tau).

Each is scored on the held-out parts (the last 20% of rows) of every recording, --eval-frames
each, closed loop in its recorded world, road-relative: at the server's set speed and at the
recorded speed, at 10, 15, 30 and 60 fps (the same simulated time at each), with irregular frames (2 to 8 frame periods apart, at
15 fps, the server reading the simulated clock), and under camera noise on the frames the
server receives (Gaussian noise of variance 0.1 on [0, 1], Lechner et al.'s lowest; a blur of 2
px). Besides autonomy: the mean |steering change| per second and the share of frames whose
steering flips sign. Results go to WORK/results.json as they come (a stopped run resumes) and
print as Markdown tables.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from recordings.experiments.results import stamp

FRAME_TWIN = Path(__file__).resolve().parents[2] / "models" / "pretrained" / "cnn_dncp_v2_frame.pt"
SEQ_LEN, CARRY = 16, 4  # the NCP stage's runs: CARRY steps of SEQ_LEN frames, the state carried between them
REFERENCE_FPS = 15.0  # another frame rate drives the simulated time of the frames asked for at this rate
E2E_EPOCHS, E2E_LR, E2E_BATCH = 2, 1e-4, 8  # the end-to-end fine-tune over a stage: epochs, Adam's rate, runs a batch

CONDITIONS = {  # name -> (speed mode, RecordedWorld keywords)
    "set speed": ("server", {}),
    "recorded speed": ("recorded", {}),
    "10 fps": ("server", {"fps": 10.0}),
    "15 fps": ("server", {"fps": 15.0}),
    "30 fps": ("server", {"fps": 30.0}),
    "60 fps": ("server", {"fps": 60.0}),
    "gaps 2-8": ("server", {"fps": 15.0, "gaps": (2, 8)}),
    "gaussian:0.1": ("server", {"perturbation": "gaussian:0.1"}),
    "blur:2": ("server", {"perturbation": "blur:2"}),
}


def sources():
    """Every training recording found, as recordings.dagger Sources (the shipped model's data)."""
    from recordings.dagger import Source
    from recordings.logs.public import training_recordings

    return [Source(p, t) for p, t in training_recordings().values()]


def drives(model: Path, srcs: list, out: Path, frames: int, seed: int, progress: bool = False) -> dict[Path, Path]:
    """`model`'s closed-loop drives over the training part of every source in `srcs`, at both
    speeds (recordings.dagger.collect; cached in `out`, where a collection cut short is driven
    again): drive folder -> the recording it drove."""
    import shutil

    from recordings.dagger import collect

    done = out / "drives.json"
    if not done.exists():
        shutil.rmtree(out, ignore_errors=True)
        runs = collect(model, srcs, out, frames, seed, progress=progress)
        done.write_text(json.dumps(runs, indent=1))
    return {Path(r["dir"]): Path(r["source"]) for r in json.loads(done.read_text()) if r["written"]}


def made_as(init: Path) -> tuple[str, float]:
    """The architecture of the model file `init` and the label smoothing (seconds) it was trained
    with (recordings.expert.SMOOTH_S where its provenance does not say): a stage or a fine-tune
    over it keeps both."""
    from models.checkpoint import read_record
    from recordings.expert import SMOOTH_S

    rec = read_record(init)
    return rec["arch"], rec.get("provenance", {}).get("smooth_s", SMOOTH_S)


def train_stage(init: Path, logs: list[Path], on_policy: dict[Path, Path], out: Path, stateful: bool, seed: int,
                epochs: int, features: dict, seq_len: int = SEQ_LEN, carry: int = CARRY, lr: float = 1e-3,
                camera_noise: str = "", min_tau: float = 0.0, max_frame_step: int = 2, ncp_scale: float = 1.0,
                keep_init: bool = True, progress: bool = False) -> Path:
    """The NCPs of `init` (its architecture and label smoothing kept: made_as) retrained over its
    frozen trunk on `logs` (their centre camera) and the `on_policy` drives (folder -> the
    recording driven), with the state carried (`stateful`) or every frame from zero (the control),
    each recording and its drives weighed as `init` was trained (--log-weight). `features`: the
    trunk's outputs, kept between the trainings that start from one model file. keep_init: `init`
    stays where no epoch beats it on validation (False: the best epoch even so)."""
    from models.train_ncps import train_ncps
    from models.training_run import TrainConfig, epochs_done
    from recordings.dagger import inherited_weights

    if epochs_done(out) >= epochs:
        return out
    arch, smooth_s = made_as(init)
    cfg = TrainConfig([str(p) for p in logs], arch, str(out), mode="sequence" if stateful else "frame",
                      force=out.exists(),  # a stage stopped part way starts again: it keeps no optimiser state
                      seq_len=seq_len, carry=carry, epochs=epochs, batch=32, lr=lr, seed=seed, smooth_s=smooth_s,
                      init=str(init), freeze_trunk=True, recovery=True, on_policy=[str(p) for p in on_policy],
                      camera_noise=camera_noise, min_tau=min_tau, max_frame_step=max_frame_step, ncp_scale=ncp_scale,
                      keep_init=keep_init,
                      log_weights=inherited_weights(init, logs, on_policy),
                      progress=progress, progress_label=out.stem,
                      extra={"source": "recordings.experiments.stateful_closed_loop"})
    return train_ncps(cfg, features)


def own_rounds(twin: Path, srcs: list, twin_drives: dict[Path, Path], work: Path, name: str, stateful: bool, seed: int,
               rounds: int, drive_frames: int, epochs: int, features: dict, round_keep: str = "best",
               progress: bool = False, **stage) -> tuple[Path, dict[Path, Path]]:
    """Round 0: the NCP stage over `twin` on the recordings and the twin's drives; each later
    round drives the model it made (its state kept if `stateful`), adds those drives and
    fine-tunes for half the epochs, keeping its init where no epoch beats it on the recordings'
    held-out frames (`round_keep` "best") or its own best epoch even so ("own"). Returns the last
    round's model and the drives it trained on."""
    logs = [s.log for s in srcs]
    model = train_stage(twin, logs, twin_drives, work / f"{name}_r0.pt", stateful, seed, epochs, features,
                        progress=progress, **stage)
    on_policy = dict(twin_drives)
    for r in range(1, rounds + 1):
        on_policy |= drives(model, srcs, work / f"drives-{name}_r{r}", drive_frames, seed * 100 + r, progress)
        model = train_stage(model, logs, on_policy, work / f"{name}_r{r}.pt", stateful, seed,
                            max(1, epochs // 2), features, keep_init=round_keep == "best", progress=progress, **stage)
    return model, on_policy


def end_to_end(init: Path, logs: list[Path], on_policy: dict[Path, Path], out: Path, stateful: bool, seed: int,
               frames: int, epochs: int = E2E_EPOCHS, seq_len: int = SEQ_LEN, carry: int = CARRY,
               lr: float = E2E_LR, augment_p: float = 0.0, camera_noise: str = "", progress: bool = False) -> Path:
    """The whole network of a stage's model `init`, trunk and NCPs, fine-tuned on `logs` (their
    centre camera, the labels smoothed as the stage's; with `augment_p` > 0 that share of the runs
    drawn augmented as bidil-train's, side cameras included: models.augment; with `camera_noise`,
    a share read perturbed so: bidil-train --camera-noise) and the `on_policy` drives, weighed as
    `init` was: `stateful`, runs of seq_len x carry frames from the zero state, the state carried
    between their windows, the real dt in seconds (bidil-train --mode sequence); the control,
    frame mode, one frame at a time from zero. Either way `frames` frames an epoch and the same
    optimiser steps (the control's batch holds a stateful batch's frames), Adam at `lr`; the best
    epoch by validation MSE is kept."""
    from models.train import train
    from models.training_run import TrainConfig, epochs_done, restart_flags
    from recordings.dagger import inherited_weights

    if epochs_done(out) >= epochs:
        return out
    run = seq_len * carry if stateful else 1
    arch, smooth_s = made_as(init)
    cfg = TrainConfig([str(p) for p in logs], arch, str(out), mode="sequence" if stateful else "frame",
                      seq_len=seq_len, carry=carry if stateful else 1, epochs=epochs,
                      batch=E2E_BATCH if stateful else E2E_BATCH * seq_len, lr=lr, seed=seed, augment_p=augment_p,
                      camera_noise=camera_noise, smooth_s=smooth_s, max_items=max(1, frames // run), precision="auto",
                      init=str(init),
                      on_policy=[str(p) for p in on_policy], log_weights=inherited_weights(init, logs, on_policy),
                      progress=progress, progress_label=out.stem, **restart_flags(out),
                      extra={"source": "recordings.experiments.stateful_closed_loop end_to_end"})
    return train(cfg)


def frames_at(frames: int, fps: float) -> int:
    """The frames at `fps` that take the simulated time of `frames` at REFERENCE_FPS (seconds
    alike at every rate: the same stretch of road at the set speed)."""
    return round(frames * fps / REFERENCE_FPS)


def condition_world(condition: str) -> tuple[str, dict]:
    """The speed mode and RecordedWorld keywords of one of CONDITIONS (its perturbation parsed)."""
    from models.perturb import parse_perturbation

    mode, kw = CONDITIONS[condition]
    return mode, {**kw, **({"perturbation": parse_perturbation(kw["perturbation"])} if "perturbation" in kw else {})}


def evaluate(model: Path, condition: str, frames: int, srcs: list) -> dict:
    """Pooled closed-loop figures of `model` over the held-out part of every source in `srcs`, per track:
    `frames` frames each, or at another frame rate the frames of the same simulated time as
    `frames` at 15 fps (so that every rate drives the same stretch of road)."""
    from recordings.scoring import drive_logs, pooled

    mode, kw = condition_world(condition)
    if "fps" in kw and "gaps" not in kw:
        frames = frames_at(frames, kw["fps"])
    out = {}
    for track in ("lake", "jungle"):
        logs = [s.log for s in srcs if s.track == track]
        out[track] = pooled(drive_logs(model, logs, "val", frames, speed_modes=(mode,), track=track, **kw)[mode])
    return out


def main(argv=None) -> None:
    p = argparse.ArgumentParser(prog="python -m recordings.experiments.stateful_closed_loop",
                                description=__doc__.splitlines()[0])
    p.add_argument("--work", type=Path, required=True)
    p.add_argument("--twin", type=Path, default=FRAME_TWIN,
                   help="the frame twin (default: the shipped frame-mode cnn_dncp_v2, the default's twin)")
    p.add_argument("--seeds", nargs="+", type=int, default=[0, 1])
    p.add_argument("--rounds", type=int, default=1, help="on-policy rounds after round 0 (default 1)")
    p.add_argument("--drive-frames", type=int, default=400)
    p.add_argument("--eval-frames", type=int, default=400)
    p.add_argument("--epochs", type=int, default=20, help="NCP epochs in round 0 (later rounds: half)")
    p.add_argument("--seq-len", type=int, default=SEQ_LEN)
    p.add_argument("--carry", type=int, default=CARRY)
    p.add_argument("--lr", type=float, default=1e-3)
    p.add_argument("--camera-noise", default="", metavar="KIND:X",
                   help="the NCP stage also trains on the centre camera perturbed so (bidil-train --camera-noise)")
    p.add_argument("--min-tau", type=float, default=0.0, metavar="S",
                   help="the NCP stage keeps every neuron's leak time constant at least S seconds "
                        "(bidil-train --min-tau)")
    p.add_argument("--kinds", nargs="+", choices=("stateful", "control"), default=["stateful", "control"])
    p.add_argument("--conditions", nargs="+", choices=list(CONDITIONS), default=list(CONDITIONS))
    p.add_argument("--models", nargs="+", metavar="NAME",
                   help="score only these (twin, stateful s0, control s0, ...; default all)")
    p.add_argument("--table", action="store_true", help="only print the tables of WORK/results.json")
    a = p.parse_args(argv)
    if a.seq_len < 1 or a.carry < 1 or a.epochs < 1:
        p.error("--seq-len, --carry and --epochs must be at least 1")
    if not a.min_tau >= 0:
        p.error("--min-tau must be >= 0 (seconds)")
    a.work.mkdir(parents=True, exist_ok=True)
    results_path = a.work / "results.json"
    results = json.loads(results_path.read_text()) if results_path.exists() else {}
    started = stamp(argv)  # each result names the commit, date, machine and command that made it
    if a.table:
        print(markdown(results, a.conditions))
        return
    srcs = sources()
    twin_drives = drives(a.twin, srcs, a.work / "drives-twin", a.drive_frames, 0)
    models, features = {"twin": a.twin}, {}
    for seed in a.seeds:
        for kind in a.kinds:
            models[f"{kind} s{seed}"], _ = own_rounds(a.twin, srcs, twin_drives, a.work, f"{kind}_s{seed}",
                                                     kind == "stateful", seed, a.rounds, a.drive_frames, a.epochs,
                                                     features, seq_len=a.seq_len, carry=a.carry, lr=a.lr,
                                                     camera_noise=a.camera_noise, min_tau=a.min_tau)
    for condition in a.conditions:
        for name, model in models.items():
            if a.models and name not in a.models:
                continue
            key = f"{name}|{condition}"
            if key in results:
                continue
            print(f"{name}: {condition}", file=sys.stderr)
            results[key] = {"model": name, "file": str(model), "condition": condition,
                            **evaluate(model, condition, a.eval_frames, srcs), "made": started}
            results_path.write_text(json.dumps(results, indent=1))
    print(markdown(results, a.conditions))


def markdown(results: dict, conditions: list[str]) -> str:
    """Autonomy per model and condition, each track; then the smoothness at the set speed."""
    names = list(dict.fromkeys(v["model"] for v in results.values()))
    out = []
    for track in ("lake", "jungle"):
        out += [f"\n{track}: autonomy, %", "| model | " + " | ".join(conditions) + " |",
                "|---|" + "---|" * len(conditions)]
        for name in names:
            cells = [results.get(f"{name}|{c}", {}).get(track, {}).get("autonomy_pct") for c in conditions]
            out.append(f"| {name} | " + " | ".join("-" if v is None else f"{v:.1f}" for v in cells) + " |")
    out += ["\nsmoothness at the set speed (lake / jungle)", "| model | |steering change| per s | sign flips, % of frames |",
            "|---|---|---|"]
    for name in names:
        r = results.get(f"{name}|set speed")
        if r:
            out.append(f"| {name} | {r['lake']['steering_change_per_s']:.3f} / {r['jungle']['steering_change_per_s']:.3f} "
                       f"| {r['lake']['sign_flip_pct']:.1f} / {r['jungle']['sign_flip_pct']:.1f} |")
    return "\n".join(out)


if __name__ == "__main__":
    main()
