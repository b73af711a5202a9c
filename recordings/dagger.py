"""bidil-dagger: on-policy rounds (DAgger, Ross, Gordon and Bagnell 2011) in the recorded world.

    bidil-dagger LOG... --init MODEL.pt --out DIR [--rounds 3] [--frames 400] [--epochs 1]
                 [--jungle LOG...] [--eval-log LOG...] [--eval-jungle LOG...] [--keep best|last] [--resume]
                 [--jungle-share S]

Behavioural cloning only ever sees where the human drove; driven closed loop, small errors
add up to views it never saw. DAgger drives the learner, labels the states it reaches with the
expert's action, adds them and trains on. Here the expert is the recorded path: a round is

1. **Drive.** The current model drives each recording's training part (its first 1 - val_frac
   of rows; the held-out part is never driven) closed loop in the recorded world
   (recordings.worlds.recorded.world), through one bidil-drive told the simulated frame
   period, at the server's set speed and at the recorded speed: ``--frames`` frames each from
   a random start. Interventions put the car back on the path, as when scoring.
2. **Label.** Every frame the model reached (not the human's 6 s takeovers after an
   intervention) is kept as the server received it (the JPEG), with
   the steering that brings the car back to the recorded path from where it was: the human's
   steering at the nearest row, smoothed as the model's labels were (its --smooth-s), plus the
   pure-pursuit correction (models.recovery.return_steering), the label of the recovery
   augmentation. Each drive is a Udacity log, DIR/round-N/<recording>-<speed>/.
3. **Train.** bidil-train fine-tunes the current model on the recordings (the recipe the model
   file names: augmentation, label smoothing, learning rate) plus every round's drives so far
   (``--on-policy``: in full, as labelled), for ``--epochs`` epochs. Each recording and its
   drives are weighed as the model was trained (--log-weight), or, with ``--jungle-share S``, so
   that the jungle's are S of the draws.
4. **Score.** Autonomy (road-relative, at the server's speed) on the held-out parts of the
   recordings, and on ``--eval-log`` recordings (other drivers) when given.

With ``--keep best`` (the default) it stops after ``--rounds`` rounds, or after the first round
whose autonomy on the held-out frames is not above the best so far, and DIR/model.pt is the best
model (round 0 is --init). With ``--keep last`` it drives every round and DIR/model.pt is the last.
The other drivers are reported, never chosen on. DIR/rounds.json holds every round's figures as
they come and DIR/rounds.png plots them; ``--resume`` goes on from the rounds a DIR holds (a stopped
run, or more ``--rounds``): a round cut short is driven again.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from dataclasses import dataclass
from datetime import datetime, timedelta
from pathlib import Path

import numpy as np

from recordings.logs.driving_log import DrivingLogWriter, read_driving_log
from recordings.logs.public import track_share_weights
from recordings.logs.segments import val_start
from recordings.expert import SMOOTH_S, PathExpert

SPEED_MODES = ("server", "recorded")


@dataclass(frozen=True)
class Source:
    """One training recording and the Udacity track it is of (for its road)."""

    log: Path
    track: str = "lake"


def drive_and_label(world, url: str, out: Path, timeout_s: float = 10.0, return_mph: float | None = None,
                    smooth_s: float = SMOOTH_S) -> dict:
    """Drive `world` (a RecordedWorld) closed loop through the server at `url`, writing every
    frame the model drove (not the human's takeovers after an intervention) with its
    return-to-path label (returning in its time at return_mph, None: the recorded speed; from
    the human's steering smoothed over smooth_s seconds) to a Udacity log in `out`. Returns the
    world's summary with the frames written."""
    from recordings.driver import server_control
    from recordings.sim_client import SimulatorClient

    expert = PathExpert(world, return_mph=return_mph, smooth_s=smooth_s)
    start = datetime(2000, 1, 1)
    with SimulatorClient(url, timeout_s=timeout_s) as client, DrivingLogWriter(out) as writer:
        client.recv_reply()
        control = server_control(client, strict=True)
        while not world.done():
            label = expert.steering()
            human = world.human_driving  # after an intervention: the recorded path, not the model's states
            obs = world.observe()
            steering, throttle = control(obs)
            if not human:
                writer.write(obs.jpeg, label, max(0.0, throttle), obs.speed_mph, brake=max(0.0, -throttle),
                             when=start + timedelta(seconds=world.sim_time_s))
            world.advance(steering, throttle)
        written = writer.rows
    return {**world.summary(), "written": written}


def training_world(source: Source, speed_mode: str, frames: int, rng: np.random.Generator, val_frac: float = 0.2):
    """The recorded world of a random stretch of `source`'s training part: up to `frames` frames
    from a random start, at least a third of that part left to drive."""
    import dataclasses

    from recordings.worlds.recorded.road import ROADS
    from recordings.worlds.recorded.world import RecordedWorld

    log = read_driving_log(source.log)
    cut = val_start(log.frames, val_frac)
    first = int(rng.integers(0, max(1, cut - cut // 3)))
    part = dataclasses.replace(log, frames=log.frames[first:cut])
    return RecordedWorld(part, road=ROADS[source.track], speed_mode=speed_mode, frames=frames)


def labelling(model: Path) -> dict:
    """How `model`'s training labels were made, for its drives' labeller (PathExpert's keywords):
    return_mph, the speed (mph) its recovery views were labelled back to the path at (its
    bidil-train --recovery-mph; None: each row's recorded speed), and smooth_s, the seconds its
    labels were smoothed over (--smooth-s; SMOOTH_S, 1.5, where the file does not say). A
    stateful stage's are its frame twin's, the init it keeps the trunk of."""
    from models.checkpoint import read_record
    from models.train_ncps import STAGE_SOURCE

    prov = read_record(model)["provenance"]
    while prov.get("source") == STAGE_SOURCE:
        prov = prov["init"]["provenance"]
    return {"return_mph": prov.get("recovery_mph"), "smooth_s": float(prov.get("smooth_s", SMOOTH_S))}


def collect(model: Path, sources: list[Source], out: Path, frames: int, seed: int,
            speed_modes=SPEED_MODES, progress: bool = True) -> list[dict]:
    """One round's drives: `model` over every source at every speed mode, logs under `out`,
    labelled as `model`'s training labels were (labelling: their --recovery-mph and --smooth-s)."""
    from tqdm import tqdm

    from recordings.scoring import by_frame_period

    how = labelling(model)
    rng = np.random.default_rng(seed)
    drives = [(s, m, training_world(s, m, frames, rng)) for s in sources for m in speed_modes]
    what = {id(world): (source, mode) for source, mode, world in drives}
    runs = []
    bar = tqdm(total=len(drives), desc=f"drive {out.name}", unit="drive", disable=not progress, file=sys.stderr)
    for world, server in by_frame_period(model, [world for _, _, world in drives]):
        source, mode = what[id(world)]
        name = "+".join(source.log.parts[-2:]) + f"-{mode}"
        runs.append({"source": str(source.log), "speed_mode": mode, "dir": str(out / name),
                     **drive_and_label(world, server.url, out / name, **how)})
        bar.update()
    bar.close()
    return runs


def score(model: Path, sources: list[Source], frames: int | None, part: str) -> dict:
    """Pooled autonomy of `model` at the server's speed over `sources` (part: val or all), and
    per track."""
    from recordings.scoring import drive_logs, pooled

    runs = {}
    for track in sorted({s.track for s in sources}):
        logs = [s.log for s in sources if s.track == track]
        runs[track] = drive_logs(model, logs, part, frames, speed_modes=("server",), track=track)["server"]
    return {**pooled([r for track_runs in runs.values() for r in track_runs]),
            **{track: pooled(track_runs) for track, track_runs in runs.items()}}


def inherited_weights(init: Path, logs: list[Path], drives: dict[Path, Path],
                      weighed: dict[str, float] | None = None) -> dict[str, float]:
    """The --log-weight values of `init`'s training that a training from it keeps: those of
    `logs`, and for each on-policy drive (`drives`: drive folder -> the recording it drove) its
    recording's. `weighed` (recording -> weight) replaces `init`'s own values."""
    from models.checkpoint import read_record
    from models.dataset import resolved

    weighed = resolved(read_record(init)["provenance"].get("log_weights", {}) if weighed is None else weighed)
    weight = lambda p: weighed.get(str(Path(p).resolve()))  # noqa: E731
    return ({str(p): weight(p) for p in logs if weight(p)}
            | {str(d): weight(src) for d, src in drives.items() if weight(src)})


def fine_tune(init: Path, logs: list[Path], on_policy: dict[Path, Path], out: Path, epochs: int, max_items: int,
              seed: int, log_weights: dict[str, float] | None = None) -> Path:
    """bidil-train from `init` with the recipe its provenance names, plus the on-policy drives
    (`on_policy`: drive folder -> the recording it drove; the precision is this machine's
    fastest, --precision auto: how fast, not what is learned). A recording's --log-weight there
    weighs it here too, and the drives of it; `log_weights` (recording -> weight) replaces those."""
    from models.checkpoint import read_record
    from models.train import train
    from models.training_run import TrainConfig

    record = read_record(init)
    prov = record["provenance"]
    recipe = {k: prov[k] for k in ("augment_p", "smooth_s", "lr", "batch", "recovery", "recovery_mph",
                                   "recovery_heading_deg", "balance", "val_frac", "brightness_shift", "colour_gain",
                                   "cast_shadow")
              if k in prov}
    weights = inherited_weights(init, logs, on_policy, log_weights)
    cfg = TrainConfig(logs=[str(p) for p in logs], arch=record["arch"], out=str(out), init=str(init),
                      epochs=epochs, max_items=max_items, seed=seed, on_policy=[str(p) for p in on_policy],
                      precision="auto", log_weights=weights,
                      extra={"source": "bidil-dagger"}, **recipe)
    return train(cfg)


def plot_rounds(rounds: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.5), dpi=100)
    x = [r["round"] for r in rounds]
    for key, label in (("held_out_frames", "held-out frames"), ("other_drivers", "other drivers")):
        for track in ("", "lake", "jungle"):  # pooled, and per track where both were scored
            if any(key not in r or (track and track not in r[key]) for r in rounds):
                continue
            ax.plot(x, [(r[key][track] if track else r[key])["autonomy_pct"] for r in rounds], "o-",
                    label=f"{label}, {track or 'pooled'}")
    ax.set_xlabel("DAgger round (0: --init)")
    ax.set_ylabel("autonomy at the set speed, %")
    ax.set_xticks(x)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


KEEP = ("best", "last")


def run_dagger(init: Path, sources: list[Source], out: Path, rounds: int = 3, frames: int = 400, epochs: int = 1,
               max_items: int = 0, eval_sources: list[Source] | None = None, eval_frames: int | None = 400,
               seed: int = 0, progress: bool = True, val_frames: int | None = 400, keep: str = "best",
               resume: bool = False, log_weights: dict[str, float] | None = None) -> list[dict]:
    """DAgger from `init` (see the module's docstring); returns the rounds' figures. Scored on
    `val_frames` frames of each recording's held-out part and `eval_frames` of each of
    `eval_sources` (None: all). `keep`: "best" (stop at the first round that does not raise the
    held-out frames' autonomy) or "last" (every round). `resume`: go on from the rounds `out`
    holds, which must have started from `init`. `log_weights` (recording -> --log-weight): how
    the rounds weigh the recordings and their drives (None: as `init` was trained)."""
    if keep not in KEEP:
        raise ValueError(f"keep must be one of {', '.join(KEEP)}, not {keep!r}")
    state = out / "rounds.json"
    if out.exists() and any(out.iterdir()) and not (resume and state.exists()):
        raise FileExistsError(f"{out} is not empty; choose another --out" + ("" if resume else ", or --resume"))
    out.mkdir(parents=True, exist_ok=True)
    log = lambda msg: print(msg, file=sys.stderr) if progress else None  # noqa: E731

    def figures(r: int, model: Path, extra: dict) -> dict:
        row = {"round": r, "model": str(model), **extra,
               "held_out_frames": score(model, sources, val_frames, "val")}
        if eval_sources:
            row["other_drivers"] = score(model, eval_sources, eval_frames, "all")
        return row

    def save(final: dict | None = None) -> None:
        state.write_text(json.dumps({"keep": keep, "log_weights": log_weights, **(final or {}), "rounds": history},
                                    indent=1))

    if state.exists():
        held = json.loads(state.read_text())
        if isinstance(held, list):  # sessions before --keep wrote the rounds alone
            held = {"rounds": held}
        history = held["rounds"]
        if Path(history[0]["model"]).resolve() != init.resolve():
            raise FileExistsError(f"{out} holds rounds from {history[0]['model']}, not from {init}")
        if "log_weights" in held and held["log_weights"] != log_weights:  # sessions before 22 do not name them
            raise FileExistsError(f"{out}'s rounds weighed the recordings {held['log_weights'] or 'as --init was'}"
                                  f", not {log_weights or 'as --init was'}: resume with their --jungle-share")
        log(f"resuming {out}: rounds 0 to {history[-1]['round']} done")
    else:
        history = [figures(0, init, {})]
        save()
        log(f"round 0 (--init): autonomy {history[0]['held_out_frames']['autonomy_pct']}% on the held-out frames")
    helps = lambda row, best: (keep == "last"  # noqa: E731
                               or row["held_out_frames"]["autonomy_pct"] > best["held_out_frames"]["autonomy_pct"])
    best, current, stopped = history[0], init, False
    for row in history[1:]:
        if not helps(row, best):
            stopped = True
            break
        best, current = row, Path(row["model"])
    drives = {Path(run["dir"]): Path(run["source"]) for row in history[1:] for run in row["drives"] if run["written"] > 0}
    for r in range(len(history), rounds + 1):
        if stopped:
            break
        shutil.rmtree(out / f"round-{r}", ignore_errors=True)  # a round cut short: driven again
        runs = collect(current, sources, out / f"round-{r}", frames, seed + r, progress=progress)
        drives |= {Path(run["dir"]): Path(run["source"]) for run in runs if run["written"] > 0}
        model = fine_tune(current, [s.log for s in sources], drives, out / f"round-{r}" / "model.pt", epochs,
                          max_items, seed + r, log_weights)
        row = figures(r, model, {"drives": runs, "on_policy_frames": sum(run["written"] for run in runs),
                                 "driven_autonomy_pct": round(float(np.mean([run["autonomy_pct"] for run in runs])), 1)})
        history.append(row)
        save()
        log(f"round {r}: {row['on_policy_frames']} on-policy frames, autonomy {row['held_out_frames']['autonomy_pct']}% "
            f"on the held-out frames" + (f", {row['other_drivers']['autonomy_pct']}% on other drivers"
                                         if eval_sources else ""))
        if not helps(row, best):  # never chosen on --eval-log
            log(f"round {r} did not help; stopping")
            break
        best, current = row, model
    shutil.copyfile(best["model"], out / "model.pt")
    save({"best_round": best["round"]})
    plot_rounds(history, out / "rounds.png")
    return history


def main(argv=None) -> None:
    p = argparse.ArgumentParser(prog="bidil-dagger", description=__doc__.splitlines()[0])
    p.add_argument("logs", nargs="*", type=Path, help="lake-track training recordings")
    p.add_argument("--jungle", nargs="+", type=Path, default=[], help="jungle-track training recordings")
    p.add_argument("--init", type=Path, required=True, help="the model to start from (trained on the same recordings)")
    p.add_argument("--out", type=Path, required=True, help="an empty or new folder for the rounds")
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--frames", type=int, default=400, help="frames driven per recording and speed each round")
    p.add_argument("--epochs", type=int, default=1, help="fine-tuning epochs per round")
    p.add_argument("--max-items", type=int, default=0, help="training items per epoch (0: all)")
    p.add_argument("--eval-log", nargs="+", type=Path, default=[], help="other drivers' lake recordings to score on")
    p.add_argument("--eval-jungle", nargs="+", type=Path, default=[], help="other drivers' jungle recordings")
    p.add_argument("--eval-frames", type=int, default=400, help="frames scored per recording (0: all)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--keep", choices=KEEP, default="best",
                   help="best: stop at the first round that does not raise the held-out frames' autonomy, keep the "
                        "best (default); last: drive every round, keep the last")
    p.add_argument("--resume", action="store_true", help="go on from the rounds --out holds")
    p.add_argument("--jungle-share", type=float, default=None, metavar="S",
                   help="the rounds draw the jungle recordings and their drives S of the time, in (0, 1) "
                        "(default: weighed as --init was trained)")
    a = p.parse_args(argv)
    sources = [Source(x, "lake") for x in a.logs] + [Source(x, "jungle") for x in a.jungle]
    evals = [Source(x, "lake") for x in a.eval_log] + [Source(x, "jungle") for x in a.eval_jungle]
    try:
        if not sources:
            raise ValueError("no training recordings")
        if min(a.rounds, a.frames, a.epochs) < 1:
            raise ValueError("--rounds, --frames and --epochs must be >= 1")
        for s in sources + evals:
            read_driving_log(s.log)
        if not a.init.is_file():
            raise ValueError(f"{a.init}: no such model file")
        weights = None if a.jungle_share is None else track_share_weights(
            [(s.log, s.track) for s in sources], "jungle", a.jungle_share)
        rounds = run_dagger(a.init, sources, a.out, a.rounds, a.frames, a.epochs, a.max_items, evals,
                            a.eval_frames or None, a.seed, keep=a.keep, resume=a.resume, log_weights=weights)
    except (ValueError, FileExistsError, OSError) as e:
        print(f"error: {e}", file=sys.stderr)
        raise SystemExit(2)
    for r in rounds:
        cells = [f"round {r['round']}: {r['held_out_frames']['autonomy_pct']}% held-out frames"]
        if "other_drivers" in r:
            cells.append(f"{r['other_drivers']['autonomy_pct']}% other drivers")
        print(", ".join(cells))


if __name__ == "__main__":
    main()
