"""Leave one driver out, closed loop: which recipe drives other drivers' roads?

    python -m recordings.experiments.closed_loop_lodo --work DIR [--hold-out NAME...] [--seeds 0]
        [--recipes sidecam recovery dagger stateful control stateful_e2e control_e2e] [--epochs 2]
        [--max-items 10000] [--dagger-rounds 2] [--dagger-keep best] [--dagger-frames 300] [--eval-frames 2000]
        [--balance P] [--jungle-share S] [--round-jungle-share S] [--recovery-mph MPH] [--recovery-heading-deg 10]
        [--smooth-s 1.5] [--seq-len 16] [--carry 4] [--stage-rounds 1] [--stage-round-keep best] [--min-tau 0]
        [--max-frame-step 2] [--ncp-scale 1] [--fps 10 15 30 60] [--recorded-speed]
        [--conditions "gaps 2-8" gaussian:0.1 blur:2]

Recordings: the public lake and jungle recordings (recordings.logs.public) and the two shared
lake logs (always in training). For each held-out recording (default: 2 lake drivers and both
jungle recordings), every recipe trains cnn_dncp_v2 in frame mode on all the others, lake and
jungle, with the same budget (--epochs of --max-items frames, Adam at 3e-4, the trunk in bf16
where the machine computes it natively, labels smoothed over --smooth-s seconds (1.5), augmentation p 0.6):

- ``sidecam``: the side cameras' fixed correction and the pixel shift (the shipped recipe);
- ``recovery``: views synthesised at random offsets and headings, with return-to-path labels
  (bidil-train --recovery, models/recovery.py);
- ``dagger``: the recovery model, then --dagger-rounds on-policy rounds over the training
  recordings (recordings/dagger.py; --dagger-keep best stops on their held-out frames, never on
  the held-out driver; last keeps every round);
- ``stateful`` and its ``control``: the dagger model's NCPs retrained over its frozen trunk on
  the training recordings and its rounds' drives, the state carried (or, the control, every
  frame from zero), then --stage-rounds rounds of their own drives (default 1), each added and
  fine-tuned on (recordings/experiments/stateful_closed_loop.py; runs of --seq-len x --carry
  frames; --stage-round-keep own: a round keeps its best epoch even where its init scores better
  on the training recordings' held-out frames); the stateful one keeps its state;
- ``stateful_e2e`` and ``control_e2e``: that stage's last model, its whole network (trunk and
  NCPs) fine-tuned on the training recordings' centre camera and every drive its rounds trained
  on, for 2 epochs of --max-items frames at 1e-4 (stateful_closed_loop.end_to_end): the stateful
  one on runs of --seq-len x --carry frames, the state carried, the real dt; the control one
  frame at a time from zero.

With --jungle-share S the jungle recordings are S of every recipe's draws (bidil-train
--log-weight; the stateful and control stages weigh them as their dagger twin did). With
--round-jungle-share S the dagger recipe's rounds draw them S of the time instead (the recovery
model it starts from keeps --jungle-share). With --recovery-mph the recovery views' labels return
to the path in their 2 s at that speed, not the recorded one (the dagger recipe's rounds label
their drives the same); with --recovery-heading-deg their heading errors span +-that many degrees.

Each is scored on the held-out recording's first --eval-frames rows: closed-loop autonomy in
its recorded world at the server's set speed (road-relative, its track's road) and open-loop
skill (1 - MSE / MSE(always 0)). With --fps, also the autonomy with the server told each of
those frame periods, over the same simulated time (--eval-frames at 15 fps); with
--recorded-speed, also at the recorded speed over the same rows; with --conditions, also with
irregular frames (each 2 to 8 frame periods after the last at 15 fps, the server reading the
simulated clock, over the same simulated time) or under camera noise on every frame the server
receives (Gaussian noise of variance 0.1 on [0, 1]; a 2 px blur). Results go to
WORK/results.json as they come, with the options each was made with (a stopped run resumes; a
result kept under other options is refused: give a new --work) and print as Markdown tables.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from models.recovery import HEADING_DEG, check_ranges
from models.results import stamp
from models.stage_options import add_stage_options, check_stage_options
from recordings.expert import SMOOTH_S
from recordings.experiments.stateful_closed_loop import condition_world, frames_at
from recordings.stages import CARRY, SEQ_LEN, frame_stage
from recordings.logs.public import track_share_weights, training_recordings

RECIPES = ("sidecam", "recovery", "dagger", "stateful", "control", "stateful_e2e", "control_e2e")
STAGES = ("stateful", "control", "stateful_e2e", "control_e2e")  # over the dagger recipe's model
# the options each recipe's result is made with (a stage's include its twin's): a result kept in
# WORK is reused only under the same ones
_FRAME = ("epochs", "max_items", "balance", "jungle_share", "smooth_s", "eval_frames")
_RECOVERY = _FRAME + ("recovery_mph", "recovery_heading_deg")
_DAGGER = _RECOVERY + ("dagger_rounds", "dagger_keep", "dagger_frames", "round_jungle_share")
_STAGE = _DAGGER + ("seq_len", "carry", "stage_rounds", "stage_round_keep", "min_tau", "max_frame_step", "ncp_scale")
OPTIONS = {"sidecam": _FRAME, "recovery": _RECOVERY, "dagger": _DAGGER, **{r: _STAGE for r in STAGES}}
CONDITIONS = ("gaps 2-8", "gaussian:0.1", "blur:2")  # stateful_closed_loop's, beyond the speed and the rate
DEFAULT_HOLD_OUT = ("2002Esala+Track2", "Chengal14+Track", "rmunoz78+Self_Driving_Car_Data", "7558422012+track3")


def train_recipe(recipe: str, logs: list[Path], out: Path, seed: int, epochs: int, max_items: int,
                 balance: float = 0.0, log_weights: dict[str, float] | None = None, recovery_mph: float = 0.0,
                 recovery_heading_deg: float = HEADING_DEG, smooth_s: float = SMOOTH_S) -> Path:
    """A frame recipe's model (sidecam or recovery): recordings.stages.frame_stage."""
    return frame_stage(logs, out, seed, epochs, max_items, recovery=recipe == "recovery", recovery_mph=recovery_mph,
                       recovery_heading_deg=recovery_heading_deg, smooth_s=smooth_s, balance=balance,
                       log_weights=log_weights)


def evaluate(model: Path, log: Path, track: str, frames: int) -> dict:
    """Closed-loop autonomy at the set speed and open-loop skill on a held-out recording, each
    with the state mode the model is served with (--state auto)."""
    from models.checkpoint import read_record
    from models.experiments.lodo import held_out, score
    from models.policy import default_state_mode

    skill = score(model, held_out(log, frames), default_state_mode(read_record(model)))["skill"]
    return {**closed_loop(model, log, track, frames), "skill_pct": round(100 * skill, 1)}


def closed_loop(model: Path, log: Path, track: str, frames: int, speed_mode: str = "server", **world_kw) -> dict:
    """Pooled closed-loop figures of `model` over the first `frames` rows of `log`'s recorded
    world at `speed_mode` (server: the set speed; recorded: each row's); world_kw: RecordedWorld's."""
    from recordings.scoring import drive_logs, pooled

    return pooled(drive_logs(model, [log], "all", frames, speed_modes=(speed_mode,), track=track,
                             **world_kw)[speed_mode])


def evaluate_fps(model: Path, log: Path, track: str, frames: int, fps: float) -> dict:
    """Closed-loop figures at the set speed at `fps` frames per simulated second (the server told
    that period): the frames of the simulated time of `frames` at 15 fps, so that every rate
    drives the same stretch of road."""
    return closed_loop(model, log, track, frames_at(frames, fps), fps=fps)


def evaluate_recorded(model: Path, log: Path, track: str, frames: int) -> dict:
    """Closed-loop figures at the recorded speed (NVIDIA's convention: the car at each row's
    recorded speed, one frame per row) over the same `frames` rows."""
    return closed_loop(model, log, track, frames, "recorded")


def evaluate_condition(model: Path, log: Path, track: str, frames: int, condition: str) -> dict:
    """Closed-loop figures at the set speed under one of CONDITIONS: irregular frames (the frames
    of the simulated time of `frames` at 15 fps, each 2 to 8 periods after the last: a fifth of
    them), or camera noise on every frame the server receives."""
    mode, kw = condition_world(condition)
    if "gaps" in kw:
        frames = round(frames * 2 / sum(kw["gaps"]))  # the mean gap, (2 + 8) / 2 periods
    return closed_loop(model, log, track, frames, mode, **kw)


def main(argv=None) -> None:
    from recordings.dagger import Source, run_dagger

    p = argparse.ArgumentParser(prog="python -m recordings.experiments.closed_loop_lodo",
                                description=__doc__.splitlines()[0])
    p.add_argument("--work", type=Path, required=True)
    p.add_argument("--hold-out", nargs="+", default=list(DEFAULT_HOLD_OUT))
    p.add_argument("--recipes", nargs="+", choices=RECIPES, default=list(RECIPES))
    p.add_argument("--seeds", nargs="+", type=int, default=[0])
    p.add_argument("--epochs", type=int, default=2)
    p.add_argument("--max-items", type=int, default=10000)
    p.add_argument("--dagger-rounds", type=int, default=2)
    p.add_argument("--dagger-keep", choices=("best", "last"), default="best",
                   help="the dagger recipe's model: the best round on the training recordings' held-out frames, "
                        "stopping at the first that does not help (default), or the last of --dagger-rounds")
    p.add_argument("--dagger-frames", type=int, default=300)
    p.add_argument("--eval-frames", type=int, default=2000)
    p.add_argument("--balance", type=float, default=0.0, metavar="POWER",
                   help="every recipe draws large steering more often (bidil-train --balance; default 0)")
    p.add_argument("--jungle-share", type=float, default=0.0, metavar="S",
                   help="every recipe draws the jungle recordings' items S of the time (bidil-train --log-weight; "
                        "stateful and control as their dagger twin; default 0: as their rows fall, 7 to 10%%)")
    p.add_argument("--round-jungle-share", type=float, default=None, metavar="S",
                   help="the dagger recipe's rounds draw the jungle recordings and their drives S of the time "
                        "(default: as --jungle-share)")
    p.add_argument("--smooth-s", type=float, default=SMOOTH_S, metavar="SECONDS",
                   help=f"every recipe's labels averaged over this centred window (bidil-train --smooth-s; "
                        f"default {SMOOTH_S:g})")
    p.add_argument("--recovery-mph", type=float, default=0.0, metavar="MPH",
                   help="the recovery views' labels return to the path at this speed (bidil-train --recovery-mph; "
                        "default 0: each row's recorded speed)")
    p.add_argument("--recovery-heading-deg", type=float, default=HEADING_DEG, metavar="DEG",
                   help=f"the recovery views' heading errors span +-DEG degrees (bidil-train --recovery-heading-deg; "
                        f"default {HEADING_DEG:g})")
    p.add_argument("--seq-len", type=int, default=SEQ_LEN, help=f"stateful and control: frames per step of a run "
                                                                 f"(default {SEQ_LEN})")
    p.add_argument("--carry", type=int, default=CARRY,
                   help=f"stateful and control: steps a run carries its state through (default {CARRY}: runs of "
                        f"{SEQ_LEN * CARRY} frames)")
    p.add_argument("--stage-rounds", type=int, default=1, metavar="N",
                   help="stateful and control: rounds of their own drives after the stage, each added and "
                        "fine-tuned on (default 1)")
    p.add_argument("--stage-round-keep", choices=("best", "own"), default="best",
                   help="stateful and control: a round's model is its best epoch on the training recordings' "
                        "held-out frames, or its init where none beats it (best, the default), or its best epoch "
                        "even so (own: its drives are always learned)")
    add_stage_options(p, "stateful and control")
    p.add_argument("--fps", nargs="+", type=float, default=[], metavar="RATE",
                   help="also score each model at these frame rates (frames per simulated second)")
    p.add_argument("--recorded-speed", action="store_true",
                   help="also score each model at the recorded speed (one frame per row, the row's speed)")
    p.add_argument("--conditions", nargs="+", choices=CONDITIONS, default=[], metavar="CONDITION",
                   help=f"also score each model under these ({', '.join(CONDITIONS)}: irregular frames, "
                        f"camera noise)")
    a = p.parse_args(argv)
    if a.seq_len < 1 or a.carry < 1 or a.stage_rounds < 1:
        p.error("--seq-len, --carry and --stage-rounds must be at least 1")
    if not a.smooth_s >= 0:
        p.error("--smooth-s must be >= 0 (seconds)")
    if any(not f > 0 for f in a.fps):
        p.error("--fps rates must be > 0 (frames per simulated second)")
    try:
        check_ranges(a.recovery_mph, a.recovery_heading_deg)
        check_stage_options(a.min_tau, a.max_frame_step, a.ncp_scale)
    except ValueError as e:
        p.error(str(e))
    if a.jungle_share and not 0 < a.jungle_share < 1:
        p.error("--jungle-share must be in (0, 1)")
    if a.round_jungle_share is not None and not 0 < a.round_jungle_share < 1:
        p.error("--round-jungle-share must be in (0, 1)")
    every = training_recordings()
    missing = [h for h in a.hold_out if h not in every]
    if missing:
        p.error(f"not found: {', '.join(missing)} (have: {', '.join(every)})")
    started = stamp(argv)  # each result names the commit, date, machine and command that made it
    results_path = a.work / "results.json"
    results = json.loads(results_path.read_text()) if results_path.exists() else {}
    made = {r: {k: getattr(a, k) for k in OPTIONS[r]} for r in a.recipes}
    for h, s, r in ((h, s, r) for h in a.hold_out for s in a.seeds for r in a.recipes):
        kept = results.get(f"{h}|{r}|{s}", {}).get("options")  # results of sessions before 22 do not name them
        if kept is None:
            continue
        was = {k: kept.get(k, p.get_default(k)) for k in OPTIONS[r]}  # made before an option was: its default
        differ = [f"--{k.replace('_', '-')} {v}" for k, v in was.items() if v != made[r][k]]
        if differ:
            p.error(f"{results_path} holds {h}|{r}|{s} made with {', '.join(differ)}: give the same, or a new --work")
    a.work.mkdir(parents=True, exist_ok=True)
    for held in a.hold_out:
        log, track = every[held]
        train_logs = [(q, t) for name, (q, t) in every.items() if name != held]
        weights = track_share_weights(train_logs, "jungle", a.jungle_share) if a.jungle_share else {}
        round_weights = (None if a.round_jungle_share is None  # None: as the recovery model was trained
                         else track_share_weights(train_logs, "jungle", a.round_jungle_share))
        for seed in a.seeds:
            for recipe in a.recipes:
                key = f"{held}|{recipe}|{seed}"
                if key in results:
                    add_conditions(results, key, log, track, a.eval_frames, results_path, a.fps, a.recorded_speed,
                                   a.conditions)
                    continue
                fold = a.work / held / f"seed{seed}"
                print(f"{held} ({track}), {recipe}, seed {seed}", file=sys.stderr)
                if recipe in STAGES:
                    from recordings.stages import end_to_end, own_rounds

                    twin = fold / "dagger" / "model.pt"
                    if not twin.exists():
                        p.error(f"{held}: the {recipe} recipe starts from the dagger recipe's model: run it first")
                    twin_drives = {Path(d["dir"]): Path(d["source"])  # every round's drives, kept or not
                                   for r in json.loads((fold / "dagger" / "rounds.json").read_text())["rounds"]
                                   for d in r.get("drives", []) if d["written"]}
                    kind = recipe.removesuffix("_e2e")
                    model, trained_on = own_rounds(twin, [Source(q, t) for q, t in train_logs], twin_drives, fold,
                                                   kind, kind == "stateful", seed, a.stage_rounds, a.dagger_frames,
                                                   20, {}, a.stage_round_keep, seq_len=a.seq_len, carry=a.carry,
                                                   min_tau=a.min_tau, max_frame_step=a.max_frame_step,
                                                   ncp_scale=a.ncp_scale)
                    if recipe != kind:
                        model = end_to_end(model, [q for q, _ in train_logs], trained_on, fold / f"{recipe}.pt",
                                           kind == "stateful", seed, a.max_items, seq_len=a.seq_len, carry=a.carry)
                    extra = {"seq_len": a.seq_len, "carry": a.carry, "stage_rounds": a.stage_rounds,
                             "stage_round_keep": a.stage_round_keep, "min_tau_s": a.min_tau,
                             "max_frame_step": a.max_frame_step, "ncp_scale": a.ncp_scale}
                elif recipe == "dagger":
                    base = train_recipe("recovery", [q for q, _ in train_logs], fold / "recovery.pt", seed, a.epochs,
                                        a.max_items, a.balance, weights, a.recovery_mph,
                                        a.recovery_heading_deg, a.smooth_s)
                    model = fold / "dagger" / "model.pt"
                    try:
                        rounds = run_dagger(base, [Source(q, t) for q, t in train_logs], fold / "dagger",
                                            a.dagger_rounds, a.dagger_frames, 1, a.max_items, [Source(log, track)],
                                            a.eval_frames, seed, keep=a.dagger_keep,
                                            resume=True,  # a stopped experiment's rounds go on
                                            log_weights=round_weights)
                    except FileExistsError as e:  # rounds from another model or weighed another way
                        p.error(f"{e} (a new --work)")
                    extra = {"keep": a.dagger_keep, "round_jungle_share": a.round_jungle_share, "rounds": [{"round": r["round"], "held_out_frames": r["held_out_frames"]["autonomy_pct"],
                                         "held_out_driver": r["other_drivers"]["autonomy_pct"]} for r in rounds]}
                else:
                    model = train_recipe(recipe, [q for q, _ in train_logs], fold / f"{recipe}.pt", seed, a.epochs,
                                         a.max_items, a.balance, weights, a.recovery_mph,
                                         a.recovery_heading_deg, a.smooth_s)
                    extra = ({"recovery_mph": a.recovery_mph, "recovery_heading_deg": a.recovery_heading_deg}
                             if recipe == "recovery" else {})
                results[key] = {"held_out": held, "track": track, "recipe": recipe, "seed": seed, "file": str(model),
                                **evaluate(model, log, track, a.eval_frames), **extra, "options": made[recipe],
                                "made": started}
                save_result(results_path, results, key)
                add_conditions(results, key, log, track, a.eval_frames, results_path, a.fps, a.recorded_speed,
                               a.conditions)
    print(markdown(results, a.hold_out, a.recipes))
    if a.fps or a.recorded_speed or a.conditions:
        print(markdown_conditions(results, a.hold_out, a.recipes, a.fps, a.recorded_speed, a.conditions))


def add_conditions(results: dict, key: str, log: Path, track: str, frames: int, path: Path, rates: list[float],
                   recorded: bool = False, conditions: list[str] = ()) -> None:
    """What results[key] lacks of: ["fps"][rate], the model's closed-loop figures at each rate;
    with `recorded`, ["recorded_speed"] at the recorded speed; ["conditions"][name] under each of
    `conditions` (CONDITIONS)."""
    def model(what: str) -> Path:
        if "file" not in results[key]:
            raise SystemExit(f"{key}: scored before results kept the model's file; rerun it in a new --work")
        print(f"{key}: {what}", file=sys.stderr)
        return Path(results[key]["file"])

    done = results[key].setdefault("fps", {}) if rates else {}
    for rate in rates:
        if f"{rate:g}" not in done:
            done[f"{rate:g}"] = evaluate_fps(model(f"{rate:g} fps"), log, track, frames, rate)
            save_result(path, results, key)
    if recorded and "recorded_speed" not in results[key]:
        results[key]["recorded_speed"] = evaluate_recorded(model("the recorded speed"), log, track, frames)
        save_result(path, results, key)
    done = results[key].setdefault("conditions", {}) if conditions else {}
    for condition in conditions:
        if condition not in done:
            done[condition] = evaluate_condition(model(condition), log, track, frames, condition)
            save_result(path, results, key)


def save_result(path: Path, results: dict, key: str) -> None:
    """Write results[key] into the results file, keeping what runs of other folds into the same
    --work wrote meanwhile (and reading theirs into `results`)."""
    from models.experiments.lodo import update_results

    results.update(update_results(path, lambda on_disk: on_disk.update({key: results[key]})))


def markdown(results: dict, held: list[str], recipes: list[str]) -> str:
    lines = ["| held-out recording | track | " + " | ".join(f"{r}: autonomy / skill" for r in recipes) + " |",
             "|---|---|" + "---|" * len(recipes)]
    for h in held:
        rows = [v for v in results.values() if v["held_out"] == h]
        if not rows:
            continue
        cells = []
        for recipe in recipes:
            got = [v for v in rows if v["recipe"] == recipe]
            cells.append(" / ".join([", ".join(f"{v['autonomy_pct']:.1f}%" for v in got) or "-",
                                     ", ".join(f"{v['skill_pct']:.1f}%" for v in got) or "-"]))
        lines.append(f"| {h} | {rows[0]['track']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def markdown_conditions(results: dict, held: list[str], recipes: list[str], rates: list[float],
                        recorded: bool = False, conditions: list[str] = ()) -> str:
    """Autonomy (departures) per model at each frame rate (and at the recorded speed, and under
    each of `conditions`)."""
    names = [f"{r:g}" for r in rates]
    heads = [f"{n} fps" for n in names] + (["recorded speed"] if recorded else []) + list(conditions)
    lines = ["| held-out recording | recipe | seed | " + " | ".join(heads) + " |",
             "|---|---|---|" + "---|" * len(heads)]
    for v in results.values():
        if v["held_out"] in held and v["recipe"] in recipes and ({"fps", "recorded_speed", "conditions"} & set(v)):
            cells = ([v.get("fps", {}).get(n) for n in names] + ([v.get("recorded_speed")] if recorded else [])
                     + [v.get("conditions", {}).get(c) for c in conditions])
            lines.append(f"| {v['held_out']} | {v['recipe']} | {v['seed']} | " + " | ".join(
                "-" if c is None else f"{c['autonomy_pct']:.1f}% ({c['interventions']})" for c in cells) + " |")
    return "\n".join(lines)


if __name__ == "__main__":
    main()
