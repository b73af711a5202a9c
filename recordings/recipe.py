"""bidil-train --recipe: every stage of the shipped default's recipe on your recordings, in one command.

    bidil-train LOG... [--jungle LOG...] --recipe default --out mine.pt [--public] [--work DIR]
                [--seed N] [--force]

A recipe is a file of settings (models/recipes/default.toml, or the path of a copy), run in order:

1. ``frame``: bidil-train --recovery, frame mode: views synthesised off the recorded path, labelled
   back to it; with lake and jungle recordings, the jungle's are ``jungle_share`` of the draws.
2. ``dagger``: bidil-dagger's rounds: the model drives each recording's training part closed loop
   in the recorded world, the frames it reaches labelled back to the path and trained on.
3. ``stateful``: its NCPs retrained over the frozen CNN as recurrent networks (the state carried,
   the real dt), on the recordings and the drives, then a round of the stage's own drives.
4. ``end_to_end``: the whole network fine-tuned on runs of frames, the state carried.

A recipe runs the stages whose tables it has, which must be the first ones: a file with only
``[frame]`` and ``[dagger]`` ends at the DAgger round, a model served every frame from the zero
state (its time unit "frame").

Then the closing report: the model's closed-loop autonomy on the held-out part (the last
``val_frac`` of rows, never trained on) of each of your recordings, in the recorded world at the
server's set speed (9 mph) with the road rule, beside the world's expert on the same frames (the
human's own line, the world's ceiling), and the open-loop skill (1 - MSE / MSE of always 0);
in the terminal and as OUT's ``.report.json``.

The stages work in WORK (default: OUT with ``.work`` for ``.pt``). Stopped (Ctrl-C, a crash), the
same command goes on from the last finished stage, within a training stage from its last
finished epoch (a DAgger round or the NCP stage is run again from its start); the result equals
an uninterrupted run's. A WORK made with other settings, recordings or seed is refused, as is an
existing OUT: --force starts again. A recording the recipe cannot use (no images, too few rows,
no steering, no side cameras, a car that never moves) is refused before any stage starts.

--public trains on the public recordings (recordings/logs/public.py) and the two shared lake logs
beside yours; with no LOG it reproduces the shipped default (up to the seed; leave the third
jungle recording out with --leave-out nicholas-necyk+self-driving-car-project, as the default
did not train on it).
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
import sys
import time
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from models.preprocess import PAPER_TOP_ROW
from models.recovery import HEADING_DEG
from models.results import stamp, write_results

RECIPES = Path(__file__).resolve().parents[1] / "models" / "recipes"
STAGES = ("frame", "dagger", "stateful", "end_to_end")
SETTINGS = {  # every setting a recipe file holds, by table ("" the top level)
    "": {"arch", "seed", "smooth_s", "val_frac", "jungle_share"},
    "frame": {"epochs", "max_items", "lr", "recovery_mph"},
    "dagger": {"rounds", "frames", "epochs", "max_items", "val_frames"},
    "stateful": {"epochs", "lr", "seq_len", "carry", "rounds", "drive_frames"},
    "end_to_end": {"epochs", "frames", "lr", "seq_len", "carry"},
    "report": {"frames"},
}
# settings a file may leave out, and their values then
OPTIONAL = {"frame": {"brightness_shift": 0.0, "colour_gain": 0.0, "cast_shadow": 0.0,
                      "recovery_heading_deg": HEADING_DEG, "crop_top": PAPER_TOP_ROW, "clahe": False},
            "stateful": {"brightness_shift": 0.0, "colour_gain": 0.0, "cast_shadow": 0.0, "distill": 0.0}}
MIN_MEDIAN_MPH = 0.5  # a recording whose car stands still has no path to drive or label


class RecipeError(ValueError):
    """A recipe, a recording or a work folder the command cannot use; said before any stage runs."""


@dataclass(frozen=True)
class Recipe:
    name: str          # "default", or the file's stem
    file: str          # the settings file, as named in the model's provenance
    settings: dict     # its tables, as read

    @property
    def stages(self) -> tuple[str, ...]:
        """The stages this recipe runs, in order: the first ones of STAGES, as many as it has tables."""
        return tuple(name for name in STAGES if name in self.settings)

    def __getitem__(self, table: str) -> dict:
        """A table's settings, an OPTIONAL one left out at its value there (`settings` stays as read)."""
        return {**OPTIONAL.get(table, {}), **self.settings[table]}

    @property
    def run_len(self) -> int:
        """The longest run of consecutive frames a stage trains or validates on."""
        return max([1] + [self[t]["seq_len"] * self[t]["carry"] for t in ("stateful", "end_to_end") if t in self.settings])


def load_recipe(name_or_path: str) -> Recipe:
    """The recipe `name_or_path`: a name under models/recipes/ (default) or a .toml file's path.
    Unknown or missing settings are refused, but for OPTIONAL ones (left out: their value there)."""
    path = Path(name_or_path)
    if path.suffix != ".toml":
        path = RECIPES / f"{name_or_path}.toml"
    if not path.is_file():
        known = ", ".join(p.stem for p in sorted(RECIPES.glob("*.toml")))
        raise RecipeError(f"no recipe {name_or_path!r}: give one of {known} or a .toml file's path")
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as e:
        raise RecipeError(f"{path}: {e}") from None
    top = {k: v for k, v in data.items() if not isinstance(v, dict)}
    settings = {"": top, **{k: v for k, v in data.items() if isinstance(v, dict)}}
    stages = [name for name in STAGES if name in settings]
    if stages != list(STAGES[:len(stages)]) or len(stages) < 2:
        raise RecipeError(f"{path}: a recipe's stages are the first ones of {', '.join(STAGES)}, in that order, "
                          f"at least frame and dagger; it has {', '.join(stages) or 'none'}")
    for table, keys in SETTINGS.items():
        if table in STAGES and table not in settings:
            continue  # a stage this recipe does not run
        have = set(settings.get(table, {})) - set(OPTIONAL.get(table, {}))
        if have != keys:
            where = f"[{table}]" if table else "the top level"
            raise RecipeError(f"{path}: {where} needs {', '.join(sorted(keys))}"
                              + (f"; unknown: {', '.join(sorted(have - keys))}" if have - keys else "")
                              + (f"; missing: {', '.join(sorted(keys - have))}" if keys - have else ""))
    if set(settings) - set(SETTINGS):
        raise RecipeError(f"{path}: unknown tables {', '.join(sorted(set(settings) - set(SETTINGS)))}")
    try:
        rel = str(path.resolve().relative_to(RECIPES.parents[1]))
    except ValueError:
        rel = str(path.resolve())
    return Recipe(path.stem, rel, settings)


def check_recording(log: Path, recipe: Recipe) -> int:
    """Refuse a recording the recipe cannot use, saying why; returns its rows."""
    from recordings.logs.driving_log import DrivingLogError, read_driving_log

    if not log.is_dir():
        raise RecipeError(f"{log}: give the recording's folder, the one that holds driving_log.csv and IMG/")
    try:
        rec = read_driving_log(log)
    except (DrivingLogError, OSError) as e:
        raise RecipeError(f"{log}: {e}") from None
    if not rec.frames:
        raise RecipeError(f"{log}: no images: none of its {len(rec.missing)} rows' centre images are in "
                          f"{rec.root / 'IMG'}")
    need = math.ceil(recipe.run_len / recipe[""]["val_frac"])
    if len(rec.frames) < need:
        raise RecipeError(f"{log}: {len(rec.frames)} frame(s) with images; the recipe needs at least {need} (its "
                          f"held-out last {recipe['']['val_frac']:.0%} must hold a run of {recipe.run_len} frames)")
    steering = np.array([f.steering for f in rec.frames])
    if np.ptp(steering) == 0:
        raise RecipeError(f"{log}: no steering: every row steers {steering[0]:g}")
    sides = sum(f.left is not None and f.right is not None for f in rec.frames)
    if sides < len(rec.frames):
        raise RecipeError(f"{log}: {len(rec.frames) - sides} of {len(rec.frames)} rows lack a left or right image; "
                          "the recovery views are warped from all three cameras")
    if np.median([f.speed_mph for f in rec.frames]) < MIN_MEDIAN_MPH:
        raise RecipeError(f"{log}: the car stands still (median speed below {MIN_MEDIAN_MPH} mph): no path to drive")
    return len(rec.frames)


def with_provenance(src: Path, out: Path, **extra) -> Path:
    """Copy model file `src` to `out` (atomically) with `extra` added to its provenance."""
    import os

    import torch

    from models.checkpoint import read_record

    record = read_record(src)
    record["provenance"] = {**record.get("provenance", {}), **extra}
    tmp = out.with_name(out.name + ".tmp")
    torch.save(record, tmp)
    os.replace(tmp, out)
    return out


class RecipeRun:
    """One run of a recipe into a work folder: its stages in order, each skipped once done."""

    def __init__(self, recipe: Recipe, sources: list, work: Path, seed: int, progress: bool = True):
        self.recipe, self.sources, self.work, self.seed = recipe, sources, work, seed
        self.logs = [s.log for s in sources]
        self.progress = progress
        self.state_file = work / "stages.json"
        self.features: dict = {}  # the frozen trunk's outputs, shared by the stateful stage's rounds

    def identity(self) -> dict:
        return {"recipe": self.recipe.settings, "seed": self.seed,
                "recordings": [[str(s.log.resolve()), s.track] for s in self.sources]}

    def open(self, force: bool) -> dict:
        """The stages done so far (none for a new or --force run); a WORK made otherwise is refused."""
        made = self.work / "recipe.json"
        if force and self.work.exists():
            shutil.rmtree(self.work)
        if self.work.exists() and any(self.work.iterdir()):
            if not made.is_file() or json.loads(made.read_text()) != self.identity():
                raise RecipeError(f"{self.work} holds a run with other settings, recordings or seed: pass --force to "
                                  "start again, or choose another --work")
        self.work.mkdir(parents=True, exist_ok=True)
        made.write_text(json.dumps(self.identity(), indent=1))
        return json.loads(self.state_file.read_text()) if self.state_file.exists() else {}

    def say(self, msg: str) -> None:
        from tqdm import tqdm

        if self.progress:
            tqdm.write(msg, file=sys.stderr)

    def weights(self) -> dict[str, float]:
        from recordings.logs.public import track_share_weights

        tracks = {s.track for s in self.sources}
        pairs = [(s.log, s.track) for s in self.sources]
        return track_share_weights(pairs, "jungle", self.recipe[""]["jungle_share"]) if len(tracks) == 2 else {}

    def frame(self) -> tuple[dict, str]:
        from models.checkpoint import read_record
        from recordings.stages import frame_stage

        s, top = self.recipe["frame"], self.recipe[""]
        out = frame_stage(self.logs, self.work / "frame.pt", self.seed, s["epochs"], s["max_items"], arch=top["arch"],
                          lr=s["lr"], recovery_mph=s["recovery_mph"], recovery_heading_deg=s["recovery_heading_deg"],
                          crop_top=s["crop_top"], clahe=s["clahe"], brightness_shift=s["brightness_shift"],
                          colour_gain=s["colour_gain"], cast_shadow=s["cast_shadow"],
                          smooth_s=top["smooth_s"],
                          val_frac=top["val_frac"], log_weights=self.weights(), progress=self.progress,
                          label="frame", extra={"source": "bidil-train --recipe frame"})
        return {"model": str(out)}, f"validation MSE {read_record(out)['metrics']['val_mse']:.4f}"

    def dagger(self, frame: dict) -> tuple[dict, str]:
        from recordings.dagger import run_dagger

        s = self.recipe["dagger"]
        out = self.work / "dagger"
        if out.exists() and not (out / "rounds.json").exists():
            shutil.rmtree(out)  # stopped before its first figures: nothing to go on from
        rounds = run_dagger(Path(frame["model"]), self.sources, out, s["rounds"], s["frames"], s["epochs"],
                            s["max_items"], None, None, self.seed, progress=self.progress,
                            val_frames=s["val_frames"], resume=True)
        drives = {d["dir"]: d["source"] for r in rounds for d in r.get("drives", []) if d["written"]}
        best = json.loads((out / "rounds.json").read_text())["best_round"]
        held = next(r for r in rounds if r["round"] == best)["held_out_frames"]["autonomy_pct"]
        return ({"model": str(out / "model.pt"), "drives": drives},
                f"round {best} kept, {held}% autonomy on {s['val_frames']} held-out frames a recording")

    def stateful(self, dagger: dict) -> tuple[dict, str]:
        from models.checkpoint import read_record
        from recordings.stages import own_rounds

        s = self.recipe["stateful"]
        drives = {Path(d): Path(src) for d, src in dagger["drives"].items()}
        model, drives = own_rounds(Path(dagger["model"]), self.sources, drives, self.work, "stateful", True,
                                   self.seed, s["rounds"], s["drive_frames"], s["epochs"], self.features,
                                   seq_len=s["seq_len"], carry=s["carry"], lr=s["lr"],
                                   brightness_shift=s["brightness_shift"], colour_gain=s["colour_gain"],
                                   cast_shadow=s["cast_shadow"], distill=s["distill"],
                                   progress=self.progress)
        return ({"model": str(model), "drives": {str(d): str(src) for d, src in drives.items()}},
                f"validation MSE {read_record(model)['metrics']['val_mse']:.4f}, the state kept through each segment")

    def end_to_end(self, stateful: dict) -> tuple[dict, str]:
        from models.checkpoint import read_record
        from recordings.stages import end_to_end

        s = self.recipe["end_to_end"]
        drives = {Path(d): Path(src) for d, src in stateful["drives"].items()}
        model = end_to_end(Path(stateful["model"]), self.logs, drives, self.work / "end_to_end.pt", True, self.seed,
                           s["frames"], s["epochs"], s["seq_len"], s["carry"], s["lr"], progress=self.progress)
        return {"model": str(model)}, f"validation MSE {read_record(model)['metrics']['val_mse']:.4f}"

    def run(self, force: bool = False) -> Path:
        """Every stage not yet done, in order; returns the last stage's model file."""
        done = self.done = self.open(force)
        if done:
            self.say(f"resuming {self.work}: {', '.join(done)} done")
        previous: dict | None = None
        stages = self.recipe.stages
        for k, name in enumerate(stages, 1):
            if name in done:
                previous = done[name]
                continue
            self.say(f"stage {k}/{len(stages)}: {name}")
            t0 = time.perf_counter()
            stage = getattr(self, name)
            result, figure = stage(previous) if previous is not None else stage()
            done[name] = previous = {**result, "figure": figure, "minutes": round((time.perf_counter() - t0) / 60, 1)}
            self.state_file.write_text(json.dumps(done, indent=1))
            self.say(f"stage {k}/{len(stages)}: {name} done in {done[name]['minutes']} min: {figure}")
        return Path(previous["model"])


def closing_report(model: Path, sources: list, frames: int | None, val_frac: float) -> dict:
    """The model beside the recorded world's expert on the held-out part of each source, and of all
    the sources of a track pooled where there are several: closed-loop autonomy at the server's set
    speed (road rule, departures), and the model's open-loop skill."""
    from models.evaluate import ZERO, evaluate
    from models.metrics import all_metrics
    from recordings.scoring import drive_logs, expert_logs, pooled

    def row(name: str, track: str, car: dict, expert: dict, skill: float) -> dict:
        return {"recording": name, "track": track, "seconds": round(car["elapsed_s"], 1),
                "autonomy_pct": round(car["autonomy_pct"], 1),
                "departures": car["interventions"], "expert_autonomy_pct": round(expert["autonomy_pct"], 1),
                "expert_departures": expert["interventions"], "skill_pct": round(100 * skill, 1)}

    rows = []
    for track in dict.fromkeys(s.track for s in sources):
        logs = [s.log for s in sources if s.track == track]
        kw = dict(speed_modes=("server",), val_frac=val_frac, track=track)
        cars = drive_logs(model, logs, "val", frames, **kw)["server"]
        experts = expert_logs(logs, "val", frames, **kw)["server"]
        steered = [r for r in evaluate([model], logs, part="val", val_frac=val_frac) if r.model != ZERO]  # log order
        skill = lambda rs: all_metrics(np.concatenate([r.predictions for r in rs]),  # noqa: E731
                                       np.concatenate([r.truth for r in rs]))["skill"]
        car_of = {Path(c["log"]).resolve(): c for c in cars}  # one server per frame period: not in log order
        rows += [row(str(log), track, car_of[Path(log).resolve()], expert, skill([r]))
                 for log, expert, r in zip(logs, experts, steered)]
        if len(logs) > 1:
            rows.append(row(f"all {track} recordings (pooled)", track, pooled(cars), pooled(experts), skill(steered)))
    return {"model": str(model), "world": "recorded", "speed": "the server's set speed (9 mph)", "rule": "road",
            "part": f"held out: the last {val_frac:.0%} of each recording", "rows": rows}


def report_table(report: dict) -> str:
    from models.results import markdown

    return markdown(["recording", "track", "s", "autonomy (departures)", "the world's expert", "open-loop skill"],
                    [[r["recording"], r["track"], f"{r['seconds']:g}", f"{r['autonomy_pct']}% ({r['departures']})",
                      f"{r['expert_autonomy_pct']}% ({r['expert_departures']})", f"{r['skill_pct']}%"]
                     for r in report["rows"]]).rstrip("\n")


def sources_for(logs: list[Path], jungle: list[Path], public: bool, leave_out: list[str]) -> tuple[list, list]:
    """(every training source, the user's own) as recordings.dagger Sources."""
    from recordings.dagger import Source
    from recordings.logs.public import training_recordings

    user = [Source(p, "lake") for p in logs] + [Source(p, "jungle") for p in jungle]
    extra = []
    if public:
        found = training_recordings()
        unknown = sorted(set(leave_out) - set(found))
        if unknown:
            raise RecipeError(f"--leave-out: no public recording {', '.join(unknown)} (found: {', '.join(found)})")
        extra = [Source(p, t) for name, (p, t) in found.items() if name not in leave_out]
        if not extra:
            raise RecipeError("--public: no public recording found (see python -m recordings.logs.public)")
    elif leave_out:
        raise RecipeError("--leave-out goes with --public")
    if not user + extra:
        raise RecipeError("no recordings: give LOG folders, or --public")
    seen = [str(s.log.resolve()) for s in user + extra]
    if len(set(seen)) != len(seen):
        raise RecipeError("a recording is given twice")
    return user + extra, user


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="bidil-train", description=__doc__.split("\n\n")[0])
    p.add_argument("logs", nargs="*", type=Path, help="your lake-track recording folders")
    p.add_argument("--jungle", nargs="+", type=Path, default=[], help="your jungle-track recording folders")
    p.add_argument("--recipe", required=True, help="default, or a recipe .toml file (models/recipes/)")
    p.add_argument("--out", required=True, type=Path, help="the model file to write (.pt)")
    p.add_argument("--public", action="store_true",
                   help="train on the public recordings and the shared lake logs beside yours")
    p.add_argument("--leave-out", nargs="+", default=[], metavar="NAME", help="--public: leave these out")
    p.add_argument("--work", type=Path, help="the stages' folder (default: OUT with .work for .pt)")
    p.add_argument("--seed", type=int, help="default: the recipe's")
    p.add_argument("--force", action="store_true", help="replace OUT and start WORK again")
    a = p.parse_args(argv)
    started = stamp(argv)  # the commit, date, machine and command, as they were when the run began
    work = a.work or a.out.with_suffix(".work")
    report_path = a.out.with_suffix(".report.json")
    try:
        recipe = load_recipe(a.recipe)
        if a.out.suffix != ".pt":
            raise RecipeError(f"--out {a.out}: a model file ends in .pt")
        for made in (a.out, report_path):
            if made.exists() and not a.force:
                raise RecipeError(f"{made} exists; pass --force to replace it, or choose another --out")
        sources, user = sources_for(a.logs, a.jungle, a.public, a.leave_out)
        rows = {str(s.log): check_recording(s.log, recipe) for s in sources}
        seed = recipe[""]["seed"] if a.seed is None else a.seed
        run = RecipeRun(recipe, sources, work, seed)
        print(f"recipe {recipe.name} ({recipe.file}), seed {seed}: {len(sources)} recordings, "
              f"{sum(rows.values())} rows; stages in {work}", file=sys.stderr)
        model = run.run(a.force)
    except (RecipeError, ValueError, FileExistsError) as e:  # a stage's refusal too (bidil-train's, bidil-dagger's)
        print(f"error: {e}", file=sys.stderr)
        raise SystemExit(2)
    except KeyboardInterrupt:
        print(f"\ninterrupted: the same command goes on from the last finished stage or epoch in {work}",
              file=sys.stderr)
        raise SystemExit(130)
    named = {"name": recipe.name, "file": recipe.file, "seed": seed, "settings": recipe.settings,
             "command": started["command"]}
    final = with_provenance(model, work / "model.pt", recipe_file=named)
    report = closing_report(final, user or sources, recipe["report"]["frames"] or None, recipe[""]["val_frac"])
    a.out.parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(final, a.out)
    stages = {name: {k: v for k, v in done.items() if k in ("figure", "minutes")} for name, done in run.done.items()}
    report_path.unlink(missing_ok=True)  # only --force gets here with one (refused above otherwise)
    write_results(report_path, {**report, "model": str(a.out), "stages": stages}, started)
    print(f"{a.out}: the recipe's model. On the held-out part of each recording ({report['world']} world, "
          f"{report['speed']}, {report['rule']} rule):")
    print(report_table(report))
    print(f"(also in {report_path}; serve it with: bidil-drive {a.out})")


def train_main(argv: list[str] | None = None) -> None:
    """The console script bidil-train: the recipe's stages with --recipe, else one bidil-train run
    (models.train)."""
    args = sys.argv[1:] if argv is None else argv
    if any(x == "--recipe" or x.startswith("--recipe=") for x in args):
        return main(argv)
    from models.train import main as train_one

    return train_one(argv)
