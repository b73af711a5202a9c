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

from models.results import stamp
from recordings.stages import CARRY, SEQ_LEN, drives, own_rounds

FRAME_TWIN = Path(__file__).resolve().parents[2] / "models" / "pretrained" / "cnn_dncp_v2_frame.pt"
REFERENCE_FPS = 15.0  # another frame rate drives the simulated time of the frames asked for at this rate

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
