"""The stages of the shipped recipe, as library functions: the frame stage, the twin's (or a
stage's) closed-loop drives, the NCPs retrained over the frozen trunk as recurrent networks with
rounds of their own drives, and the whole network fine-tuned end to end with the state carried.
bidil-train --recipe (recordings/recipe.py) runs them in order; the experiments
(recordings/experiments/stateful_closed_loop.py, closed_loop_lodo.py) compare them with controls."""

from __future__ import annotations

import json
from pathlib import Path

from models.preprocess import PAPER_TOP_ROW

SEQ_LEN, CARRY = 16, 4  # the NCP stage's runs: CARRY steps of SEQ_LEN frames, the state carried between them
E2E_EPOCHS, E2E_LR, E2E_BATCH = 2, 1e-4, 8  # the end-to-end fine-tune over a stage: epochs, Adam's rate, runs a batch


def frame_stage(logs: list[Path], out: Path, seed: int, epochs: int, max_items: int, *, arch: str = "cnn_dncp_v2",
                lr: float = 3e-4, recovery: bool = True, recovery_mph: float = 0.0,
                recovery_heading_deg: float | None = None, crop_top: int = PAPER_TOP_ROW, clahe: bool | float = False,
                smooth_s: float | None = None, val_frac: float = 0.2,
                balance: float = 0.0, log_weights: dict[str, float] | None = None, brightness_shift: float = 0.0,
                colour_gain: float = 0.0, cast_shadow: float = 0.0, bins: int = 0, progress: bool = False, label: str = "",
                extra: dict | None = None) -> Path:
    """The frame stage: `arch` trained in frame mode on `logs` (bidil-train) for `epochs` of
    `max_items` fresh frames at Adam's `lr`, --precision auto, the labels smoothed over `smooth_s`
    seconds (default recordings.expert.SMOOTH_S); with `recovery`, views synthesised off the path
    with labels back to it in 2 s at `recovery_mph` (0: each row's recorded speed), else the side
    cameras and pixel shifts; `crop_top`, `clahe`, `brightness_shift`, `colour_gain`, `cast_shadow`:
    bidil-train --crop-top, --clahe, --brightness-shift, --colour-gain, --cast-shadow; `bins`: bidil-train
    --bins (the mean read out). A run stopped part
    way goes on from its last finished epoch; a finished one is kept."""
    from models.recovery import HEADING_DEG
    from models.train import train
    from models.training_run import TrainConfig, epochs_done, restart_flags
    from recordings.expert import SMOOTH_S

    if epochs_done(out) >= epochs:
        return out
    views = {"recovery_mph": recovery_mph, "recovery_heading_deg": recovery_heading_deg or HEADING_DEG} if recovery else {}
    return train(TrainConfig(logs=[str(p) for p in logs], arch=arch, out=str(out), epochs=epochs, max_items=max_items,
                             lr=lr, precision="auto", smooth_s=SMOOTH_S if smooth_s is None else smooth_s,
                             val_frac=val_frac, seed=seed, recovery=recovery, **views, crop_top=crop_top, clahe=clahe,
                             balance=balance,
                             log_weights=log_weights or {}, brightness_shift=brightness_shift,
                             colour_gain=colour_gain, cast_shadow=cast_shadow, bins=bins,
                             progress=progress,
                             progress_label=label,
                             **restart_flags(out), extra=extra or {}))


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
                brightness_shift: float = 0.0, colour_gain: float = 0.0, cast_shadow: float = 0.0, keep_init: bool = True,
                distill: float = 0.0, teacher: Path | None = None, progress: bool = False) -> Path:
    """The NCPs of `init` (its architecture and label smoothing kept: made_as) retrained over its
    frozen trunk on `logs` (their centre camera) and the `on_policy` drives (folder -> the
    recording driven), with the state carried (`stateful`) or every frame from zero (the control),
    each recording and its drives weighed as `init` was trained (--log-weight). `features`: the
    trunk's outputs, kept between the trainings that start from one model file. `brightness_shift`,
    `colour_gain`, `cast_shadow`: a share of the runs reads features of frames lit as the frame stage's
    augmentation (bidil-train --freeze-trunk --colour-gain). `distill`: that share of the loss fits
    what the frame model `teacher` steers (bidil-train --distill). keep_init: `init` stays where no
    epoch beats it on validation (False: the best epoch even so)."""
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
                      brightness_shift=brightness_shift, colour_gain=colour_gain, cast_shadow=cast_shadow,
                      keep_init=keep_init,
                      distill=distill, teacher=str(teacher) if distill else "",
                      log_weights=inherited_weights(init, logs, on_policy),
                      progress=progress, progress_label=out.stem,
                      extra={"source": "recordings.stages.train_stage"})
    return train_ncps(cfg, features)


def own_rounds(twin: Path, srcs: list, twin_drives: dict[Path, Path], work: Path, name: str, stateful: bool, seed: int,
               rounds: int, drive_frames: int, epochs: int, features: dict, round_keep: str = "best",
               progress: bool = False, **stage) -> tuple[Path, dict[Path, Path]]:
    """Round 0: the NCP stage over `twin` on the recordings and the twin's drives; each later
    round drives the model it made (its state kept if `stateful`), adds those drives and
    fine-tunes for half the epochs, keeping its init where no epoch beats it on the recordings'
    held-out frames (`round_keep` "best") or its own best epoch even so ("own"). With a `distill`
    share in `stage`, every round also fits `twin`'s steering. Returns the last round's model and
    the drives it trained on."""
    logs = [s.log for s in srcs]
    if stage.get("distill"):
        stage["teacher"] = twin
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
                      extra={"source": "recordings.stages.end_to_end"})
    return train(cfg)
