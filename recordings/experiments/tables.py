"""The docs' tables of figures, generated from the result files under docs/results/.

    python -m recordings.experiments.tables            # which generated tables differ from their files
    python -m recordings.experiments.tables --write    # rewrite them

A generated table sits in a page between ``<!-- table: NAME -->`` and ``<!-- /table -->``; NAME
is one of TABLES below, each a function of the result files it names, or ``printed:FILE:K``: the
K-th table a bench printed, from its ``--json`` file docs/results/FILE.json
(models/results.py). tests/test_docs.py checks
that every one in the docs equals what its files give.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from functools import lru_cache
from pathlib import Path

from models.results import markdown

REPO = Path(__file__).resolve().parents[2]
RESULTS = REPO / "docs" / "results"
PAGES = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]
BLOCK = re.compile(r"(<!-- table: ([\w:-]+) -->\n)(.*?)(<!-- /table -->)", re.DOTALL)
EXPERT = "the recorded path's expert"  # the autonomy table's name for the world's ceiling
# The default (and its twin) is measured in the NOW files, under the names "default" and
# "frame_twin": the default shipped 2026-12-25 (the colour recipe, its NCPs reading the light). The
# SHIFTED ones hold the default it replaced (2026-12-24, the brightness shifted; what the
# experiments of 2026-12-24 and 2026-12-25 were decided against), the UNSHIFTED ones the default
# before that (the same recipe without the shift) under the same names, the "-2026-12-24" ones the
# default before that (labels smoothed over 1.5 s); the undated ones the default shipped
# 2026-12-21 to 2026-12-24, beside every other model.
FILES = ("lake-held-out", "jungle-held-out", "jungle-unseen-driver", "domains", "domains-lake")
NOW = {f: f"{f}-light" for f in FILES}
SHIFTED = {f: f"{f}-shift" for f in FILES}
SHIFTED_NAME = "the shifted default (2026-12-24)"
UNSHIFTED = {f: f"{f}-labels05" for f in FILES}
UNSHIFTED_NAME = "the unshifted default (2026-12-24)"
# The jungle's whole road (the recorded world since 2026-12-24 reads its painted centre line): the
# shifted default and every other model; the SHIFTED files were measured on the human's lane +-2.5 m,
# the world before. The NOW files are on the whole road.
JUNGLE = {f: f"{f}-paint" for f in ("jungle-held-out", "jungle-unseen-driver")}
BEFORE = "the default of 2026-12-21"
DEFAULT_RUN = "recipe-e12-colour-light-s0"  # the default's closing report: its recipe's seed-0 run


@lru_cache(maxsize=None)
def results(name: str) -> dict:
    return json.loads((RESULTS / f"{name}.json").read_text())


def cell(figures: dict) -> str:
    """Autonomy and departures, as every closed-loop table writes them: "70.1% (16)"."""
    return f"{figures['autonomy_pct']:.1f}% ({figures['interventions']})"


def autonomy(file: str, model: str) -> dict:
    """The pooled figures at the server's speed of `model` in an autonomy-table result file."""
    return results(file)["models"][model]["server"]["pooled"]


def seconds(file: str) -> str:
    """The simulated seconds the default drove in an autonomy-table result file."""
    return f"{autonomy(file, 'default')['elapsed_s']:,.0f} s"


def sim_cells(file: str, model: str, track: str | None = None, seeds=(0,)) -> tuple[int, int]:
    cells = [c for k, c in results(file)["sim"][model].items()
             if (track is None or k.split("/")[0] == track) and int(k.split("/")[2]) in seeds]
    return sum(c["held"] for c in cells), len(cells)


def held(file: str, model: str, track: str | None = None, seeds=(0,)) -> str:
    return "{}/{}".format(*sim_cells(file, model, track, seeds))


def readme_default() -> str:
    """The README's table: the default, its twin and the authors' cnn beside the world's ceiling."""
    link = "[autonomy](docs/closed-loop.md#the-jungle-judged-again)"
    sim = lambda f, m: f"{held(f, m)}; {held(f, m, seeds=(0, 1, 2))}"  # noqa: E731

    def row(what: str, file: str, authors: str) -> list[str]:
        now = NOW[file]
        return [what.format(s=seconds(now)), *[cell(autonomy(now, m)) for m in ("default", "frame_twin")],
                cell(autonomy(authors, "authors_cnn")), cell(autonomy(now, EXPERT))]

    lake = row("lake, the 10 recordings' held-out parts ({s})", "lake-held-out", "lake-held-out-authors-cnn")
    lake[1] = lake[1].replace(")", " departures)")
    return markdown(
        ["frames", "the default", "its frame twin", "the authors' cnn", "the world's ceiling", "command"],
        [[*lake, link], [*row("jungle, the 2 recordings' held-out parts ({s})", "jungle-held-out",
                              JUNGLE["jungle-held-out"]), link],
         [*row("jungle, a driver none trained on (nicholas-necyk, {s})", "jungle-unseen-driver",
               JUNGLE["jungle-unseen-driver"]),
          "the same"],
         ["bidil-sim, 3 tracks x 4 weathers, commanded 9 mph, 90 s: cells whose car never leaves the road "
          "(seed 0; seeds 0-2)", sim(NOW["domains"], "default"), sim(NOW["domains"], "frame_twin"),
          sim("domains", "authors_cnn"), "", "[domains](docs/generalisation.md)"]])


def jungle_judged_again() -> str:
    """docs/closed-loop.md: every shipped model and the authors' on the jungle's whole road (the
    world since 2026-12-24: its painted centre line) and on the human's lane (the world before)."""
    groups = [("**the world's ceiling** (the expert, the human's steering)", [EXPERT]),
              (SHIFTED_NAME, ["default"]), (f"{SHIFTED_NAME}'s frame twin", ["frame_twin"]),
              ("cnn / cnn_ncp / cnn_dncp (shipped)", ["cnn", "cnn_ncp", "cnn_dncp"]),
              ("cnn_dncp_v3 / cnn_dncp_v4 (shipped)", ["cnn_dncp_v3", "cnn_dncp_v4"]),
              ("sim_cnn_dncp_v2 (shipped, bidil-sim's lake only)", ["sim_cnn_dncp_v2"]),
              ("authors' cnn", ["authors_cnn"]),
              ("authors' cnn_ncp / cnn_dncp", ["authors_cnn_ncp", "authors_cnn_dncp"]),
              ("authors' cnn_dncp_v2", ["authors_cnn_dncp_v2"]),
              ("authors' cnn_dncp_v3 / cnn_dncp_v4", ["authors_cnn_dncp_v3", "authors_cnn_dncp_v4"])]
    # the lane world's figures: the shifted default and twin in the SHIFTED files, the rest in the undated ones
    lane = lambda f, n: SHIFTED[f] if n in ("default", "frame_twin") else f  # noqa: E731
    rows = []
    for label, names in groups:
        row = [label]
        for f in ("jungle-held-out", "jungle-unseen-driver"):
            row += [" / ".join(cell(autonomy(JUNGLE[f], n)) for n in names),
                    " / ".join(cell(autonomy(lane(f, n), n)) for n in names)]
        if names == [EXPERT]:
            row = [label, *[f"**{c}**" if k % 2 == 0 else c for k, c in enumerate(row[1:])]]
        rows.append(row)
    return markdown(["driver", f"held-out jungle parts (rmunoz78, 7558422012: {seconds(JUNGLE['jungle-held-out'])}), "
                     "the whole road", "the human's lane (before)",
                     f"nicholas-necyk, a driver no model trained on ({seconds(JUNGLE['jungle-unseen-driver'])}), "
                     "the whole road", "the human's lane"], rows)


LOST_ORDER = ("lake", "jungle", "desert")


def lost_by_cell(file: str, model: str) -> dict[tuple[str, str], tuple[int, int]]:
    """bidil-sim's cells of `model` in a domains file: (track, weather) -> (seeds lost, seeds driven)."""
    lost: dict = {}
    for key, c in results(file)["sim"][model].items():
        track, weather, _ = key.split("/")
        n, of = lost.get((track, weather), (0, 0))
        lost[(track, weather)] = (n + (not c["held"]), of + 1)
    return lost


def domains_cells() -> str:
    """docs/generalisation.md: bidil-sim's cells, seed 0 by track and seeds 0 to 2."""
    labels = {"default": BEFORE, "frame_twin": f"{BEFORE}'s frame twin", "sim_cnn_dncp_v2":
              "sim_cnn_dncp_v2 (bidil-sim's lake)"}
    sim = results("domains")["sim"]
    archs = ("cnn", "cnn_ncp", "cnn_dncp", "cnn_dncp_v2", "cnn_dncp_v3", "cnn_dncp_v4", "sim_cnn_dncp_v2")
    rank = lambda m: (m.startswith("authors_"), archs.index(m.removeprefix("authors_"))  # noqa: E731
                      if m.removeprefix("authors_") in archs else len(archs), m)
    order = [(NOW["domains"], "default", "default (cnn_dncp_v2.pt)"),
             (NOW["domains"], "frame_twin", "its frame twin (cnn_dncp_v2_frame.pt)"),
             (SHIFTED["domains"], "default", SHIFTED_NAME), (SHIFTED["domains"], "frame_twin", f"{SHIFTED_NAME}'s twin"),
             (UNSHIFTED["domains"], "default", UNSHIFTED_NAME),
             (UNSHIFTED["domains"], "frame_twin", f"{UNSHIFTED_NAME}'s twin")]
    order += [("domains", m, labels[m]) for m in ("default", "frame_twin") if m in sim]
    order += [("domains", m, labels.get(m, m.replace("authors_", "the authors' ") if m.startswith("authors_")
                                        else f"{m} (shipped)"))
              for m in sorted((m for m in sim if m not in ("default", "frame_twin")), key=rank)]
    rows = []
    for file, model, label in order:
        always = [(t, w) for (t, w), (n, of) in lost_by_cell(file, model).items() if n == of]
        by_track = "; ".join(f"{t} " + ", ".join(w for tt, w in always if tt == t) for t in LOST_ORDER
                             if any(tt == t for tt, _ in always))
        for t in LOST_ORDER:
            by_track = by_track.replace(f"{t} day, dusk, night, rain", f"every {t} cell")
        rows.append([label, *[held(file, model, t) for t in LOST_ORDER], held(file, model),
                     held(file, model, seeds=(0, 1, 2)), by_track or "none"])
    return markdown(["model", "seed 0: lake", "jungle", "desert", "all 12", "seeds 0 to 2: all 36",
                     "cells lost (at every seed)"], rows)


PERTURBATIONS = {"clean": "clean", "brightness:0.3": "brightness +0.3", "brightness:-0.3": "brightness -0.3",
                 "gamma:2": "gamma 2", "blur:2": "blur 2 px", "gaussian:0.1": "Gaussian noise 0.1",
                 "jpeg:20": "JPEG quality 20"}


def domains_perturbations() -> str:
    """docs/generalisation.md: the held-out jungle parts under each camera perturbation, on the human's
    lane (the world before 2026-12-24 at 5a8e645): the defaults of 2026-12-24 and 2026-12-21, the authors'."""
    shifted, prev, rec = (results(f)["recorded"] for f in (SHIFTED["domains"], UNSHIFTED["domains"], "domains"))
    columns = [(shifted, "default"), (shifted, "frame_twin"), (prev, "default"), (rec, "default"), (rec, "authors_cnn"),
               (rec, "authors_cnn_dncp_v2")]
    return markdown(["camera", SHIFTED_NAME, "its frame twin", UNSHIFTED_NAME, BEFORE, "authors' cnn",
                     "authors' cnn_dncp_v2"],
                    [[label, *[cell(r[f"jungle-held-out/{p}"][m]) for r, m in columns]]
                     for p, label in PERTURBATIONS.items()])


def lake_perturbations() -> str:
    """docs/generalisation.md: the default and the one it replaced on the lake's held-out parts under each perturbation."""
    rec, prev = (results(f)["recorded"] for f in (NOW["domains-lake"], SHIFTED["domains-lake"]))
    return markdown(["camera", f"default (held-out parts of 10 recordings, {rec['lake-held-out/clean']['default']['elapsed_s']:,.0f} s)",
                     SHIFTED_NAME],
                    [["(the world's ceiling: its expert reads no frame)", cell(rec["lake-held-out/clean"]["ceiling"]),
                      cell(prev["lake-held-out/clean"]["ceiling"])],
                     *[[label, cell(rec[f"lake-held-out/{p}"]["default"]), cell(prev[f"lake-held-out/{p}"]["default"])]
                       for p, label in PERTURBATIONS.items()]])


ABLATION = (  # (result file, model, what it was trained on, arch)
    ("domains-paper-recipe", "paper_cnn_dncp_v2", "the two shared lake logs (1,397 rows)", "cnn_dncp_v2"),
    ("domains-paper-recipe", "paper_cnn", "the two shared lake logs", "cnn"),
    ("domains-paper-recipe", "paper_public_cnn_dncp_v2",
     "the shared logs and the 8 public lake recordings (42,975 rows; 6 epochs of 15,000 frames)", "cnn_dncp_v2"),
)


def ablation() -> str:
    """docs/generalisation.md: the paper's recipe and each component added: bidil-sim's cells at
    seed 0 and, where the step was scored there, the real jungle (recorded world, every frame)."""
    def real(file: str, model: str, group: str) -> str:
        rec = results(file).get("recorded", {}).get(f"{group}/clean", {})
        return cell(rec[model]) if model in rec else "-"

    steps = [(f, m, what, arch, f) for f, m, what, arch in ABLATION]
    if (RESULTS / "ablation.json").exists():  # a step's real-jungle figures may sit in a later step's file
        steps += [(x["file"], x["model"], x["trained_on"], x["arch"], x.get("recorded_file", x["file"]))
                  for x in results("ablation")["steps"]]
    rows = [[what, arch, *[held(f, m, t) for t in LOST_ORDER], held(f, m), real(r, m, "jungle-held-out"),
             real(r, m, "jungle-unseen-driver")] for f, m, what, arch, r in steps]
    rows.append([f"{BEFORE} (every stage, lake and jungle; the recovery labels at the recorded speed)",
                 "cnn_dncp_v2", *[held("domains", "default", t) for t in LOST_ORDER], held("domains", "default"),
                 real("domains", "default", "jungle-held-out"), cell(autonomy("jungle-unseen-driver", "default"))])
    rows.append(["(the authors' checkpoints)", "cnn / cnn_dncp_v2",
                 *[f"{held('domains', 'authors_cnn', t)} / {held('domains', 'authors_cnn_dncp_v2', t)}"
                   for t in LOST_ORDER],
                 f"{sim_cells('domains', 'authors_cnn')[0]} / {sim_cells('domains', 'authors_cnn_dncp_v2')[0]}",
                 " / ".join(real("domains", m, "jungle-held-out") for m in ("authors_cnn", "authors_cnn_dncp_v2")),
                 " / ".join(cell(autonomy("jungle-unseen-driver", m)) for m in ("authors_cnn", "authors_cnn_dncp_v2"))])
    return markdown(["trained on", "arch", "lake", "jungle", "desert", "all 12", "real jungle: held-out parts",
                     "a driver none trained on"], rows)


LADDER = ("frame", "dagger", "stateful", "end_to_end")  # the shipped recipe's stages, in order


def ladder() -> str:
    """docs/generalisation.md: the shipped recipe's stages one at a time at its three training
    seeds: bidil-sim's 12 cells (renderer seed 0), the real jungle, the sharp steering reproduced,
    and each stage against the one before, paired over (seed, jungle group) units."""
    from recordings.experiments.compare import paired_difference

    d, sharp = results("domains-ladder"), results("sharp-steering-ladder")["models"]

    def name(rung: str, seed: int) -> str:  # a DAgger round not kept leaves the frame model: the same weights
        return f"{rung}_s{seed}" if f"{rung}_s{seed}" in d["sim"] else f"frame_s{seed}"

    def units(rung: str) -> list[tuple[float, float]]:
        return [(float(r["interventions"]), float(r["elapsed_s"])) for seed in (0, 1, 2)
                for g in ("jungle-held-out", "jungle-unseen-driver") for r in [d["recorded"][f"{g}/clean"][name(rung, seed)]]]

    rows = []
    for k, rung in enumerate(LADDER):
        names = [name(rung, seed) for seed in (0, 1, 2)]
        vs = ""
        if k:
            vs = paired_difference(units(rung), units(LADDER[k - 1])).brief()
        rows.append([rung, ", ".join(f"{sim_cells('domains-ladder', m)[0]}" for m in names),
                     ", ".join(held("domains-ladder", m, "desert") for m in names),
                     " / ".join(cell(d["recorded"]["jungle-held-out/clean"][m]) for m in names),
                     " / ".join(cell(d["recorded"]["jungle-unseen-driver/clean"][m]) for m in names),
                     ", ".join(f"{sharp[m]['share']:.2f}" for m in names), vs])
    return markdown(["stage (each over the one before)", "bidil-sim cells of 12 (training seeds 0, 1, 2)", "of them the desert's",
                     "real jungle, held-out parts", "the unseen jungle driver", "sharp steering reproduced",
                     "against the stage before: departures per 100 s, 95% interval"], rows)


def report_cell(report: str, track: str) -> str:
    """A closing report's drives of `track`'s recordings, pooled, as cell() writes them: its pooled
    row where it has one, else (the older reports, or one recording) its drives summed."""
    from recordings.experiments.compare import report_drives, runs_units
    from recordings.worlds.recorded.world import INTERVENTION_S

    pooled = [r for r in results(report)["rows"] if r["recording"] == f"all {track} recordings (pooled)"]
    if pooled:
        return f"{pooled[0]['autonomy_pct']:.1f}% ({pooled[0]['departures']})"
    u = runs_units(list(report_drives(results(report), track).values()))
    d, t = sum(x for x, _ in u), sum(y for _, y in u)
    return f"{100 * (1 - INTERVENTION_S * d / t):.1f}% ({d:.0f})"


def reports_compared(pairs: list[tuple[str, str]], track: str | None) -> str:
    """A against B over (A's closing report, B's) pairs (training seeds, folds), paired by the
    recordings of `track` (None: every track) both reports drove: the difference per 100 s, its interval, the verdict."""
    from recordings.experiments.compare import paired_difference, report_drives, runs_units

    a, b = [], []
    for ra, rb in pairs:
        da, db = (report_drives(results(r), track) for r in (ra, rb))
        both = [g for g in da if g in db]
        a += [da[g] for g in both]
        b += [db[g] for g in both]
    return paired_difference(runs_units(a), runs_units(b)).brief()


def sim_held(file: str) -> int:
    """The bidil-sim cells held at renderer seed 0 by the one model of a domains file."""
    return sim_cells(file, next(iter(results(file)["sim"])))[0]


SMOOTHING = {1.5: "recovery9", 0.75: "smooth075", 0.5: "smooth05"}  # labels smoothed over (s): the runs' file stem


def smoothing() -> str:
    """docs/generalisation.md: the recipe with its labels smoothed over 1.5, 0.75 and 0.5 s, each
    training seed's closing report (recipe-*.json: the held-out parts) and domains file (bidil-sim's
    12 cells at renderer seed 0, the unseen jungle driver), against 1.5 s paired over (seed, log)."""

    def runs(stem: str) -> list[str]:  # the training seeds' file stems, seed 0 first
        return [f"{stem}{sfx}" for sfx in ("", "-s1", "-s2") if (RESULTS / f"recipe-{stem}{sfx}.json").exists()]

    def unseen(run: str) -> str:
        rec = results(f"domains-recipe-{run}")["recorded"].get("jungle-unseen-driver/clean", {})
        return next((cell(v) for k, v in rec.items() if k != "ceiling"), "-")

    base = runs(SMOOTHING[1.5])
    rows = []
    for s_, stem in SMOOTHING.items():
        mine = runs(stem)
        pairs = [(f"recipe-{run}", f"recipe-{other}") for run, other in zip(mine, base)]  # by training seed
        vs = [reports_compared(pairs, track) for track in ("lake", "jungle")] if s_ != 1.5 else []
        rows.append([f"{s_:g} s", ", ".join(str(i) for i in range(len(mine))),
                     ", ".join(str(sim_held(f"domains-recipe-{r}")) for r in mine),
                     " / ".join(report_cell(f"recipe-{r}", "lake") for r in mine),
                     " / ".join(report_cell(f"recipe-{r}", "jungle") for r in mine),
                     " / ".join(unseen(r) for r in mine), *(vs or ["", ""])])
    return markdown(["labels smoothed over", "training seeds", "bidil-sim cells of 12", "lake held-out parts",
                     "jungle held-out parts", "the unseen jungle driver", "lake against 1.5 s: per 100 s, 95% interval",
                     "jungle against 1.5 s"], rows)


FOLDS = {  # the driver left out -> (its track, the fold's closing report, its domains file) under docs/results
    "nicholas-necyk": ("jungle", "recipe-smooth05", "domains-recipe-smooth05"),  # the default's own training run
    "rmunoz78": ("jungle", "recipe-fold-rmunoz78", "domains-fold-rmunoz78"),
    "7558422012": ("jungle", "recipe-fold-7558422012", "domains-fold-7558422012"),
    "2002Esala": ("lake", "recipe-fold-2002Esala", "domains-fold-2002Esala"),
    "Chengal14": ("lake", "recipe-fold-Chengal14", "domains-fold-Chengal14"),
}


def fold_unseen(driver: str, suffix: str = "", name: str | None = None) -> dict:
    """A fold's drives of the driver it left out, by perturbation ("clean" first): {"model", "ceiling"};
    `suffix`: another run of the fold (its domains file's name ends so); `name`: the model of that
    file to read (None: its one model), the drives it has no figures for left out."""
    track, _, file = FOLDS[driver]
    return {k.split("/")[1]: {"model": r[name] if name else next(v for n, v in r.items() if n != "ceiling"),
                              **({"ceiling": r["ceiling"]} if "ceiling" in r else {})}
            for k, r in results(file + suffix)["recorded"].items()
            if k.startswith(f"{track}-unseen-driver/") and (name is None or name in r)}


def worst_perturbation(unseen: dict) -> str:
    """fold_unseen's worst camera perturbation and the model's drive under it ("-" if none was measured)."""
    worst = min((p for p in unseen if p != "clean"), key=lambda p: unseen[p]["model"]["autonomy_pct"], default=None)
    return f"{PERTURBATIONS[worst]}: {cell(unseen[worst]['model'])}" if worst else "-"


def folds() -> str:
    """docs/generalisation.md: the shipped recipe on each leave-one-driver-out fold: the left-out
    driver's whole recording (clean, the world's ceiling beside it, and the worst perturbation
    where measured), bidil-sim's 12 cells at renderer seed 0, and the closing report's held-out
    parts of the fold's training recordings, against the default's (paired over the recordings
    both trained on)."""
    default = FOLDS["nicholas-necyk"][1]

    def parts(report: str, track: str) -> str:
        if report == default:
            return report_cell(report, track)
        return f"{report_cell(report, track)}; {reports_compared([(report, default)], track)}"

    rows = []
    for driver, (track, report, file) in FOLDS.items():
        unseen = fold_unseen(driver)
        clean = unseen["clean"]
        rows.append([driver, track, f"{clean['model']['elapsed_s']:,.0f} s", cell(clean["model"]),
                     cell(clean["ceiling"]), worst_perturbation(unseen), str(sim_held(file)), parts(report, "lake"),
                     parts(report, "jungle")])
    return markdown(["driver left out", "track", "its drive (9 mph)", "the fold's model there", "the world's ceiling",
                     "its worst camera perturbation", "bidil-sim cells of 12",
                     "held-out parts, lake (against the default over the recordings both trained on: per 100 s, 95% "
                     "interval)", "held-out parts, jungle"],
                    rows)


SHIFT_FOLDS = ("nicholas-necyk", "rmunoz78", "7558422012", "2002Esala", "Chengal14")
FRAME_SHIFTED = ("nicholas-necyk", "2002Esala", "Chengal14")  # run with the shift in the frame stage only ("-shift")


def shifted(driver: str) -> str:
    """The file suffix of a fold's run with the shift in the frame stage and the DAgger round:
    "-shift-all"; the nicholas-necyk fold's round was not kept (it tied the frame stage on the
    held-out frames, and a tie keeps the earlier model), so that run is the frame-only one to the
    last weight: its files are the "-shift" ones."""
    return "-shift" if driver == "nicholas-necyk" else "-shift-all"


def shift_folds() -> str:
    """docs/light.md: the recipe with brightness_shift = 0.2 against the recipe without it on each
    fold: the left-out driver's whole recording (the shift in the frame stage only, and in the
    DAgger round too; the latter's worst of the six perturbations where measured), bidil-sim's 12
    cells at renderer seed 0, the held-out parts (paired by recording)."""
    from recordings.experiments.compare import paired_difference, runs_units

    rows, clean = [], {}  # clean: the left-out driver's drive per fold, (shifted, the recipe's)
    for driver in SHIFT_FOLDS:
        track, report, file = FOLDS[driver]
        base, both = fold_unseen(driver), fold_unseen(driver, shifted(driver))
        clean[driver] = (both["clean"]["model"], base["clean"]["model"])
        frame = fold_unseen(driver, "-shift") if driver in FRAME_SHIFTED else None
        vs = paired_difference(runs_units([both["clean"]["model"]]), runs_units([base["clean"]["model"]])).brief()
        rows.append([driver, track, f"{base['clean']['model']['elapsed_s']:,.0f} s", cell(base["clean"]["model"]),
                     cell(frame["clean"]["model"]) if frame else "-", cell(both["clean"]["model"]), vs,
                     worst_perturbation(both),
                     " / ".join([str(sim_held(file)), str(sim_held(file + "-shift")) if frame else "-",
                                 str(sim_held(file + shifted(driver)))]),
                     *[f"{report_cell(report + shifted(driver), t)}; "
                       f"{reports_compared([(report + shifted(driver), report)], t)}" for t in ("lake", "jungle")]])
    for track in ("lake", "jungle"):  # the left-out drivers of a track, pooled
        drivers = [d for d in SHIFT_FOLDS if FOLDS[d][0] == track]
        a, b = ([clean[d][k] for d in drivers] for k in (0, 1))
        rows.append([f"the {len(drivers)} {track} drivers, pooled", track, "", "", "", "",
                     paired_difference(runs_units(a), runs_units(b)).brief(), "", "", "", ""])
    pairs = [(FOLDS[d][1] + shifted(d), FOLDS[d][1]) for d in SHIFT_FOLDS]
    rows.append(["the five folds' held-out parts, pooled", "", "", "", "", "", "", "", "",
                 *[reports_compared(pairs, t) for t in ("lake", "jungle")]])
    return markdown(["driver left out", "track", "its drive (9 mph)", "the recipe there", "shifted: the frame stage",
                     "shifted: the frame stage and DAgger", "the latter against the recipe (per 100 s, 95% interval)",
                     "its worst camera perturbation", "bidil-sim cells of 12: the recipe / frame / frame and DAgger",
                     "held-out parts, lake: frame and DAgger shifted (against the recipe, paired by recording)",
                     "held-out parts, jungle"], rows)


def jungle_whole_road() -> str:
    """docs/generalisation.md: the default's recipe on the real jungle's whole road (the world since
    2026-12-24) against the human's lane (the world before), the same models: the held-out parts,
    the default's left-out driver, and each other jungle fold's model on the driver it left out."""
    rows = []
    for what, paint, lane in [
            ("held-out parts of rmunoz78, 7558422012 (the default of 2026-12-24)", autonomy(JUNGLE["jungle-held-out"], "default"),
             autonomy(SHIFTED["jungle-held-out"], "default")),
            ("nicholas-necyk, left out (the default of 2026-12-24: its fold is that default's own run)",
             autonomy(JUNGLE["jungle-unseen-driver"], "default"), autonomy(SHIFTED["jungle-unseen-driver"], "default")),
            *[(f"{d}, left out (its fold's model)", autonomy(f"jungle-fold-{d}-paint", "default"),
               fold_unseen(d, shifted(d))["clean"]["model"]) for d in ("rmunoz78", "7558422012")]]:
        rows.append([what, f"{paint['elapsed_s']:,.0f} s", cell(paint), cell(lane)])
    return markdown(["jungle frames", "driven (9 mph)", "the whole road", "the human's lane (before)"], rows)


def paired_by_log(a: tuple[list[str], str], b: tuple[list[str], str]) -> str:
    """A against B, each (autonomy-table result files, model), paired by the logs both drove
    (compare.paired_by_log): the table cell's brief."""
    from recordings.experiments import compare

    drives = lambda files, model: {g: r for f in files for g, r in compare.autonomy_drives(results(f), model).items()}  # noqa: E731
    return compare.paired_by_log(drives(*a), drives(*b)).brief()


FRAME_HEADS = [  # (what, file suffix, model name); the twin's files are the default's
    ("the twin (MSE, 6 epochs)", None, "frame_twin"),
    ("bins, mean, 6 epochs", "-bins21-paint", "frame_bins_21_mean"),
    ("bins, mode, 6 epochs", "-bins21-mode-paint", "frame_bins_21_mode"),
    ("bins, mean, 12 epochs", "-bins21-e12-paint", "frame_bins_21_e12_mean"),
    ("bins, mode, 12 epochs", "-bins21-e12-mode-paint", "frame_bins_21_e12_mode"),
    ("MSE, 12 epochs (the twin's run resumed)", "-frame-e12-paint", "frame_e12"),
]


def frame_heads() -> str:
    """docs/experiments.md: the default's frame stage with a bins head, and for 12 epochs, against
    its twin: the jungle's held-out parts and unseen driver, the lake's held-out parts."""
    def files(suffix: str | None) -> tuple[list[str], list[str]]:
        if suffix is None:
            return [JUNGLE["jungle-held-out"], JUNGLE["jungle-unseen-driver"]], [SHIFTED["lake-held-out"]]
        return [f"jungle-held-out{suffix}", f"jungle-unseen-driver{suffix}"], [f"lake-held-out{suffix}"]

    (tj, tl), rows = files(None), []
    for what, suffix, name in FRAME_HEADS:
        jungle, lake = files(suffix)
        vs = ([paired_by_log((jungle, name), (tj, "frame_twin")), paired_by_log((lake, name), (tl, "frame_twin"))]
              if suffix else ["", ""])
        rows.append([what, *(cell(autonomy(f, name)) for f in (*jungle, *lake)), *vs])
    return markdown(["frame stage", "jungle held-out", "nicholas-necyk", "lake held-out", "jungle, against the twin",
                     "lake, against the twin"], rows)


def shift_lake_perturbations() -> str:
    """docs/light.md: the lake folds' left-out drivers under each camera perturbation, the recipe
    without the shift and with it in the frame stage and DAgger round, paired over the two drivers."""
    from recordings.experiments.compare import paired_difference, runs_units

    lake = [d for d in SHIFT_FOLDS if FOLDS[d][0] == "lake"]
    runs = {d: (fold_unseen(d, shifted(d)), fold_unseen(d)) for d in lake}
    rows = []
    for p, label in PERTURBATIONS.items():
        a, b = ([runs[d][k][p]["model"] for d in lake] for k in (0, 1))
        rows.append([label, *[cell(x) for x in (*b, *a)], paired_difference(runs_units(a), runs_units(b)).brief()])
    return markdown(["camera", *[f"the recipe, {d} left out" for d in lake], *[f"shifted, {d} left out" for d in lake],
                     "shifted against the recipe (per 100 s, 95% interval over the drivers)"], rows)


def folds_lake_perturbations() -> str:
    """docs/generalisation.md: the lake folds' left-out drivers under each camera perturbation."""
    lake = [d for d, (track, _, _) in FOLDS.items() if track == "lake"]
    unseen = {d: fold_unseen(d) for d in lake}
    return markdown(["camera", *[f"{d} left out ({unseen[d]['clean']['model']['elapsed_s']:,.0f} s)" for d in lake]],
                    [[label, *[cell(unseen[d][p]["model"]) if p in unseen[d] else "-" for d in lake]]
                     for p, label in PERTURBATIONS.items()])


DARKNESS = (  # (row, the file's suffix after the fold's domains file, the model's name there; None: the fold's)
    ("the recipe: the fold's model (cnn_dncp_v2, every stage)", "", None),
    ("its stateful stage", "-stages", "stateful"),
    ("its frame twin (DAgger)", "-stages", "frame_twin"),
    ("its frame stage (before DAgger)", "-head", "frame_cnn_dncp_v2"),
    ("the same frame stage on the lake recordings only (no jungle)", "-ladder", "lake_frame_recovery"),
    ("the same, without the recovery views (the side cameras and pixel shifts)", "-ladder", "lake_frame"),
    ("the recipe with the brightness also shifted (brightness_shift = 0.2), every stage", "-shift", "shift"),
    ("its stateful stage", "-shift-stages", "shift_stateful"),
    ("its frame twin (DAgger)", "-shift-stages", "shift_frame_twin"),
    ("its frame stage", "-ladder", "shift_frame"),
    ("the same recipe with the DAgger round drawing the shift too, every stage", "-shift-all", None),
    ("its stateful stage", "-shift-all-stages", "shift_all_stateful"),
    ("its frame twin (the DAgger round drawing the shift)", "-shift-all-stages", "shift_all_frame_twin"),
    ("the recipe's frame stage with arch cnn", "-head", "frame_cnn"),
    ("the paper's recipe here, on the two shared lake logs: cnn_dncp_v2", "-paper", "paper_cnn_dncp_v2"),
    ("the same: cnn", "-paper", "paper_cnn"),
    ("the authors' cnn_dncp_v2", "-authors-cnn_dncp_v2", "authors_cnn_dncp_v2"),
    ("the authors' cnn", "-authors-cnn", "authors_cnn"),
)


def darkness() -> str:
    """docs/light.md: the lake folds' left-out drivers, clean and darkened by 0.3, for the fold's
    model and its earlier stages, the frame stage taken apart and with the brightness shifted, the
    paper's recipe as reproduced here and the authors' checkpoints (none trained on those drivers)."""
    from recordings.experiments.compare import paired_difference, runs_units

    lake = [d for d, (track, _, _) in FOLDS.items() if track == "lake"]
    rows, base = [], None
    for label, suffix, name in DARKNESS:
        drives = [fold_unseen(d, suffix, name) for d in lake]
        dark = runs_units([u["brightness:-0.3"]["model"] for u in drives])  # the units, one per driver
        rows.append([label, *[cell(u[p]["model"]) for u in drives for p in ("clean", "brightness:-0.3")],
                     paired_difference(dark, base).brief() if base is not None else ""])
        base = dark if base is None else base  # the first row: the fold's model
    return markdown(["model", *[f"{d} left out: {what}" for d in lake for what in ("clean", "darkened by 0.3")],
                     "darkened, against the fold's model (per 100 s, 95% interval over the drivers)"], rows)


def short(recording: str) -> str:
    return recording.split("+")[0] if not recording.startswith("shared+") else recording.split("+")[1]


def short_path(path: str) -> str:
    """short() of a recording's folder: its public name (the part with "+") or its folder name."""
    return short(next((q for q in reversed(Path(path).parts) if "+" in q), Path(path).name))


def summary(rows: list[dict], speed: str) -> str:
    """One cell for several recordings: those charged a departure, then the rest."""
    charged = [r for r in rows if r[speed]["interventions"]]
    if len(rows) > 1 and not charged:
        return f"100.0% each (0 in {sum(r[speed]['elapsed_s'] for r in rows):,.0f} s)"
    if len(rows) <= 3:
        return " / ".join(cell(r[speed]) + (": " + ", ".join(f"{r[speed][k]} {k}" for k in ("edge", "tracking")
                                                              if r[speed].get(k)) if speed == "server" and
                                            r[speed]["interventions"] else "") for r in rows)
    return ", ".join(f"{cell(r[speed])} on {short(r['recording'])}" for r in charged) + \
        f", 100.0% on the other {len(rows) - len(charged)}"


def ceiling() -> str:
    """docs/closed-loop.md: the world's expert on every training recording, in the world now and before."""
    lane = {"lake": "narrowing fit (now)", "jungle": "narrowing fit, the human's lane (before)"}
    fixed = {t: "fixed 30 m fit (before)" for t in ("lake", "jungle")}
    paint = {"jungle": "its painted centre line (now)"}
    files = [("ceiling-paint", "the human's steering", paint), ("ceiling", "the human's steering", lane),
             ("ceiling-before", "the human's steering", fixed), ("ceiling-paint-labeller-0.5s", "the labeller at 0.5 s", paint),
             ("ceiling-labeller-0.5s", "the labeller at 0.5 s", lane),
             ("ceiling-labeller", "DAgger's labeller (1.5 s)", lane), ("ceiling-before-labeller", "DAgger's labeller (1.5 s)", fixed)]
    rows = []
    for f, expert, worlds in files:
        for track, label in (("lake", "the {n} lake ones"), ("jungle", "{names}")):
            group = [r for r in results(f)["rows"] if r["track"] == track]
            if track in worlds and group:
                name = label.format(n=len(group), names=" / ".join(short(r["recording"]) for r in group))
                rows.append([name, worlds[track], expert, summary(group, "server"), summary(group, "recorded")])
    return markdown(["recordings", "the world", "the expert", "9 mph", "the recorded speed"], rows)


def public_recordings(track: str) -> str:
    """docs/training.md: the public recordings the project trains on (recordings/logs/public.py)."""
    from recordings.logs.public import TRACKS

    return markdown(["repository", "commit", "folder", "rows", "note"],
                    [[f"`{r.repo}`", f"`{r.commit[:12]}`", f"`{r.folder or '.'}`", f"{r.rows:,}", r.note]
                     for r in TRACKS[track]])


def world_validation_panel() -> str:
    """docs/closed-loop.md: the validation panel in bidil-sim and in the recorded world of its logs."""
    from recordings.experiments.world_validation import table

    r = results("world-validation-2026-12-15-panel")
    return table(r["results"], r["widths"]) + "\n"


def world_validation_checks() -> str:
    """docs/closed-loop.md: the validation's three requirements per track."""
    from recordings.experiments.world_validation import stayed_on_road

    r = results("world-validation-2026-12-15-panel")
    rows = []
    for track in r["widths"]:
        runs = [m[track] for m in r["results"].values() if track in m]
        on = [x for x in runs if stayed_on_road(x["sim"])]
        off = [x for x in runs if not stayed_on_road(x["sim"])]
        c = r["checks"][track]
        rows.append([track, f"{'no' if c['stayed_on_but_below_95'] else 'yes'} "
                            f"({sum(x['recorded']['autonomy_pct'] == 100.0 for x in on)} of {len(on)} at 100%)",
                     f"{'no' if c['left_but_not_charged'] else 'yes'} "
                     f"({sum(x['recorded']['interventions'] > 0 for x in off)} of {len(off)})",
                     f"{c['spearman']:.3f}", "PASS" if c["passed"] else "FAIL"])
    return markdown(["track", "every model on the road all lap scores >= 95%", "every model that left the road is "
                     "charged", "Spearman (>= 0.8)", "verdict"], rows)


def road_half_widths() -> str:
    """docs/closed-loop.md: the recorded world's road half-widths (recordings/worlds/recorded/road.py's
    ROADS) and those measured from bidil-sim's expert laps (the validation's result file)."""
    from recordings.worlds.recorded.road import ROADS
    from recordings.worlds.synthetic.track import TRACKS

    flag = {"lake": " (`--track lake`, the default)", "jungle": " (`--track jungle`)"}
    now = results("centre-lines")["half_widths"]

    def measured(t: str) -> str:
        each = ", ".join(f"{short_path(k)} {w:.2f}" for k, w in now[t]["each_m"].items())
        to = " to the edge lines" if now[t].get("to") == "edge lines" else ""
        return f"{now[t]['together_m']:.2f} m{to} together ({each})"

    rows = [[f"Udacity {t}{flag[t]}", f"{road.half_width_m:g} m", road.note.split(": ", 1)[1],
             measured(t) if t in now else "-"] for t, road in ROADS.items()]
    sim = results("world-validation-2026-12-15-panel")["widths"]
    rows.append(["bidil-sim " + ", ".join(sim), ", ".join(f"{w:.2f}" for w in sim.values()) + " m",
                 "the expert laps of the validation below (the truth: "
                 + ", ".join(f"{TRACKS[t].half_width_m:.1f}" for t in sim) + " m)", "the same"])
    return markdown(["track", "half-width", "chosen on", "measured now (centre-lines.json)"], rows)


def camera_geometry() -> str:
    """docs/closed-loop.md: the Udacity camera's calibration as fitted (python -m
    recordings.experiments.calibration --json) beside what the code uses (recordings/logs/camera.py)."""
    import math

    from recordings.logs.camera import UDACITY_CAMERA as c
    from recordings.logs.camera import CameraGeometry

    f = CameraGeometry(**results("camera-calibration")["geometry"])
    horizon = lambda g: f"row {g.horizon_row:g} of 160 (pitch {math.degrees(g.pitch_rad):.1f} degrees down)"  # noqa: E731
    return markdown(["", "fitted", "used (`UDACITY_CAMERA`)"], [
        ["focal length", "(not fitted)", f"{c.focal_px:.1f} px (Unity's default)"],
        ["horizon", horizon(f), horizon(c)],
        ["camera height", f"{f.height_m:.2f} m", f"{c.height_m:.2f} m"],
        ["left / right camera offset", f"{f.side_offset_m:.2f} m", f"{c.side_offset_m:.2f} m"]])


def camera_photometric() -> str:
    """docs/closed-loop.md: the calibration's road-region grey-level errors, centre image against
    the left and right ones (python -m recordings.experiments.calibration --json)."""
    r = results("camera-calibration")
    return markdown(["", "raw", "after a 2 px blur"], [
        ["unwarped", f"{r['side_raw_unwarped']:.1f}", f"{r['side_blurred_unwarped']:.1f}"],
        ["warped with the fitted geometry (4 numbers for all frames)", f"{r['side_raw_warped']:.1f}",
         f"{r['side_blurred_warped']:.1f}"],
        ["a free homography per pair from ORB matches (8 numbers per pair)", f"{r['side_raw_orb_homography']:.1f}",
         f"{r['side_blurred_orb_homography']:.1f}"],
        [f"forward steps (each frame to the next, {r['forward_steps']} steps)",
         f"{r['forward_raw_unwarped']:.1f} -> {r['forward_raw_warped']:.1f}",
         f"{r['forward_blurred_unwarped']:.1f} -> {r['forward_blurred_warped']:.1f}"]])


def centre_lines() -> str:
    """docs/closed-loop.md: the centre line's two estimates against bidil-sim's truth, and where
    they put real humans (python -m recordings.experiments.centre_lines --json)."""
    r = results("centre-lines")
    err = lambda e: f"{e['median_m']:.3f} / {e['p95_m']:.2f} m"  # noqa: E731
    kinds = ("lowpass", "lowpass_fixed", "images", "paint")
    rows = [[f"bidil-sim {t} (error median / p95)", *[err(x[k]) for k in kinds]] for t, x in r["sim"].items()]
    for track in ("lake", "jungle"):
        real = [x for x in r["real"] if x["track"] == track]
        names = ", ".join(short_path(x["recording"]) for x in real)
        rows.append([f"{track}: {names} (human past the edge)",
                     *[", ".join(f"{x[k]:.1f}%" for x in real) for k in kinds]])
    return markdown(["recording", "low-pass, the narrowing fit (the lake's)", "low-pass, the fixed 30 m fit",
                     "images", "painted centre line (the jungle's)"], rows)


def architectures() -> str:
    """docs/models.md: the six networks, from models/nets.py's table."""
    from models.nets import ARCHITECTURES, CNN_HEAD, FEATURES, PILOTNET

    def layer(spec: tuple) -> str:
        kind, *args = spec
        return {"conv": lambda f, k, st: f"conv {f} {k}x{k} s{st}", "pool": lambda n: f"maxpool {n}",
                "dropout": lambda r: f"dropout {r:g}"}[kind](*args)

    def ncp(p: tuple) -> str:
        inter, command, motor, s_fan, i_fan, rec, m_fan = p
        return (f"inter {inter}, command {command}, motor {motor} (fanouts {s_fan}, {i_fan}, recurrent {rec}, "
                f"fan-in {m_fan})")

    rows = []
    for name, a in ARCHITECTURES.items():
        trunk = (("PilotNet: " if a["trunk"] == PILOTNET else "") + ", ".join(map(layer, a["trunk"]))
                 + f", dense {FEATURES}")
        head = (f"dense {', '.join(map(str, CNN_HEAD))}, 1" if not a["ncps"] else
                ncp(a["ncps"][0]) if len(a["ncps"]) == 1 else
                "two NCPs, the mean of their outputs: " + "; ".join(ncp(q) for q in a["ncps"]))
        rows.append([f"`{name}`", trunk, head])
    return markdown(["name", "trunk", "head"], rows)


def sharp_steering() -> str:
    """docs/generalisation.md: the share of the human's sharp jungle steering each model reproduces."""
    r = results("sharp-steering-jungle")
    return markdown(["model", "frames (human abs > 0.4)", "human mean abs", "model mean abs", "share reproduced",
                     "largest abs prediction"],
                    [[name, str(x["frames"]), f"{x['human_mean_abs']:.3f}", f"{x['model_mean_abs']:.3f}",
                      f"{x['share']:.2f}", f"{x['max_abs']:.2f}"] for name, x in r["models"].items()])


def frame_rates(file: str) -> str:
    """A frame_rates result file's table: each model at 10 and 60 fps (docs/generalisation.md: the
    12-epoch models and the pair shipped then, frame-rates-e12; docs/state.md: the default shipped
    2026-12-25 and its twin, frame-rates-light)."""
    from recordings.experiments.frame_rates import table

    r = results(file)
    return table(r["rows"], {path: name for name, path in r["names"].items()})


E12_SEEDS = (  # (row, training seed, bidil-sim's file and name, the real frames: autonomy files' suffix and name,
    # or a closing report's file; the unseen driver's file and name, or None where not driven)
    ("the 12-epoch recipe", 0, "domains-e12-candidate", "default", ("-e12-candidate", "default"),
     ("jungle-unseen-driver-e12-candidate", "default")),
    ("its frame twin (DAgger)", 0, "domains-e12-candidate", "frame_twin", ("-e12-candidate", "frame_twin"),
     ("jungle-unseen-driver-e12-candidate", "frame_twin")),
    ("the 12-epoch recipe", 1, "domains-e12-s1", "stateful_s1", "recipe-e12-s1", None),
    ("its frame twin (DAgger)", 1, "domains-e12-s1", "twin_s1", None, None),
    ("with colour gains, every stage", 0, "domains-e12-colour-stateful", "colour_stateful_s0",
     "recipe-e12-colour-stateful-s0", ("jungle-unseen-driver-e12-colour-stateful", "colour_stateful_s0")),
    ("with colour gains, every stage but the end-to-end fine-tune", 0, "domains-e12-colour-stages",
     "colour_stateful_r1_s0", ("-e12-colour-stage", "colour_stateful_stage_s0"),
     ("jungle-unseen-driver-e12-colour-stage", "colour_stateful_stage_s0")),
    ("with colour gains, every stage but the end-to-end fine-tune", 1, "domains-e12-colour-stage-s1",
     "colour_stateful_stage_s1", "recipe-e12-colour-stage-s1", None),
    ("with colour gains, to its DAgger round", 0, "domains-e12-colour", "colour_twin_s0", "recipe-e12-colour-s0",
     ("jungle-unseen-driver-e12-colour", "colour_twin_s0")),
    ("with colour gains, to its DAgger round", 1, "domains-e12-colour", "colour_twin_s1", "recipe-e12-colour-s1",
     ("jungle-unseen-driver-e12-colour", "colour_twin_s1")),
)


def held_out_cells(real: tuple[str, str] | str | None) -> list[str]:
    """The lake's and the jungle's held-out parts: from autonomy files (their suffix, the model), a
    closing report's file, or "-" where not driven."""
    if isinstance(real, tuple):
        return [cell(autonomy(f"{t}-held-out{real[0]}", real[1])) for t in ("lake", "jungle")]
    return [report_cell(real, t) for t in ("lake", "jungle")] if real else ["-", "-"]


def e12_seeds() -> str:
    """docs/generalisation.md: the 12-epoch recipe at two training seeds, stateful and its twin, and
    with colour gains: bidil-sim's cells over renderer seeds 0 to 2 by track, the real frames."""
    rows = []
    for what, seed, sim, name, real, unseen in E12_SEEDS:
        rows.append([what, str(seed), *[held(sim, name, t, (0, 1, 2)) for t in LOST_ORDER],
                     held(sim, name, seeds=(0, 1, 2)), *held_out_cells(real),
                     cell(autonomy(*unseen)) if unseen else "-"])
    return markdown(["model", "training seed", "bidil-sim, seeds 0-2: lake", "jungle", "desert", "all 36",
                     "lake held-out parts", "jungle held-out parts", "nicholas-necyk (unseen)"], rows)


STAGE_VARIANTS = (  # (row, training seed, bidil-sim's file and name, the real frames as held_out_cells takes them)
    ("the DAgger model (the twin)", 1, "domains-e12-colour", "colour_twin_s1", "recipe-e12-colour-s1"),
    ("its stateful stage", 1, "domains-e12-colour-stage-s1", "colour_stateful_stage_s1", "recipe-e12-colour-stage-s1"),
    ("the stage reading the light", 1, "domains-e12-colour-light-s1", "colour_light_s1", "recipe-e12-colour-light-s1"),
    ("the stage on runs of 256 frames", 1, "domains-e12-colour-carry16-s1", "colour_carry16_s1",
     "recipe-e12-colour-carry16-s1"),
    ("the DAgger model (the twin)", 0, "domains-e12-colour", "colour_twin_s0", "recipe-e12-colour-s0"),
    ("its stateful stage", 0, "domains-e12-colour-stages", "colour_stateful_r1_s0",
     ("-e12-colour-stage", "colour_stateful_stage_s0")),
    ("the stage reading the light", 0, "domains-e12-colour-light-s0", "colour_light_s0", DEFAULT_RUN),
    ("the same, fitting its twin half-way (distill 0.5)", 0, "domains-distill-s0", "distill_s0", "recipe-distill-s0"),
    ("the DAgger model (the twin)", 2, "domains-e12-colour-light-s2", "colour_twin_s2",
     ("-e12-colour-twin-s2", "colour_twin_s2")),
    ("the stage reading the light", 2, "domains-e12-colour-light-s2", "colour_light_s2", "recipe-e12-colour-light-s2"),
    ("the same, fitting its twin half-way (distill 0.5)", 2, "domains-distill-s2", "distill_s2", "recipe-distill-s2"),
)


def stage_variants() -> str:
    """docs/state.md: the colour recipe's stateful stage, as shipped and changed, against the DAgger
    model it starts from: bidil-sim's cells over renderer seeds 0 to 2, the ones lost, the real frames."""
    rows = []
    for what, seed, sim, name, real in STAGE_VARIANTS:
        lost = ", ".join(f"{t} {w} ({n} of {of})" for (t, w), (n, of) in lost_by_cell(sim, name).items() if n)
        rows.append([what, str(seed), *[held(sim, name, t, (0, 1, 2)) for t in LOST_ORDER],
                     held(sim, name, seeds=(0, 1, 2)), lost or "none", *held_out_cells(real)])
    return markdown(["model (the colour recipe)", "training seed", "bidil-sim, seeds 0-2: lake", "jungle", "desert",
                     "all 36", "cells lost (renderer seeds)", "lake held-out parts", "jungle held-out parts"], rows)


COLOUR_FOLDS = ("nicholas-necyk", "rmunoz78", "7558422012", "2002Esala", "Chengal14")
NICK_COLOUR = {"colour_twin": ("jungle-unseen-driver-e12-colour", "domains-e12-colour", "colour_twin_s0"),
               "colour_light": ("jungle-unseen-driver-e12-colour-light", "domains-e12-colour-light-s0",
                                "colour_light_s0")}  # the nicholas-necyk fold is the recipe's own run (seed 0)


def colour_folds() -> str:
    """docs/state.md: the colour recipe (its DAgger model, and its stateful stage reading the light)
    against the shipped recipe on each leave-one-driver-out fold: the left-out driver's whole
    recording (the worst camera perturbation where measured), bidil-sim's 12 cells at renderer seed 0;
    the stateful one against the default's fold, paired by driver, and pooled by track."""
    from recordings.experiments.compare import paired_difference, runs_units

    rows, pairs = [], {}
    for driver in COLOUR_FOLDS:
        track, _, file = FOLDS[driver]
        if driver == "nicholas-necyk":
            base, base_sim = autonomy(JUNGLE["jungle-unseen-driver"], "default"), sim_cells(SHIFTED["domains"], "default")[0]
            ours = {k: autonomy(a, m) for k, (a, _, m) in NICK_COLOUR.items()}
            sims = {k: sim_cells(d, m)[0] for k, (_, d, m) in NICK_COLOUR.items()}
            worst = ("-", "-")
        else:
            unseen = fold_unseen(driver, shifted(driver))
            base = autonomy(f"jungle-fold-{driver}-paint", "default") if track == "jungle" else unseen["clean"]["model"]
            base_sim = sim_held(file + shifted(driver))
            colour = {k: fold_unseen(driver, "-colour", k) for k in ("colour_twin", "colour_light")}
            ours = {k: u["clean"]["model"] for k, u in colour.items()}
            sims = {k: sim_cells(file + "-colour", k)[0] for k in colour}
            worst = (worst_perturbation(unseen), worst_perturbation(colour["colour_light"]))
        pairs[driver] = (ours["colour_light"], base)
        rows.append([driver, track, f"{base['elapsed_s']:,.0f} s", cell(base), cell(ours["colour_twin"]),
                     cell(ours["colour_light"]),
                     f"{paired_difference(runs_units([ours['colour_light']]), runs_units([base])).difference:+.2f}",
                     f"{worst[0]} / {worst[1]}", f"{base_sim} / {sims['colour_twin']} / {sims['colour_light']}"])
    for track in ("jungle", "lake"):
        drivers = [d for d in COLOUR_FOLDS if FOLDS[d][0] == track]
        if len(drivers) < 3:  # two units' bootstrap only spans their two differences: no interval worth the name
            continue
        a, b = ([pairs[d][k] for d in drivers] for k in (0, 1))
        rows.append([f"the {len(drivers)} {track} drivers, pooled", track, "", "", "", "",
                     paired_difference(runs_units(a), runs_units(b)).brief(), "", ""])
    return markdown(["driver left out", "track", "its drive (9 mph)", "the shifted default's fold", "colour: the DAgger model",
                     "colour: the stateful stage with the light", "the latter against the shifted default's fold: "
                     "departures per 100 s (pooled: 95% interval)", "worst camera perturbation: the shifted default's fold / the stateful "
                     "colour model", "bidil-sim cells of 12, seed 0: shifted default / DAgger / stateful"], rows)


def sim_unit(file: str, model: str, seeds=(0,)) -> tuple[float, float]:
    """bidil-sim's cells of `model` at `seeds` as one unit for compare: (cells lost, simulated s)."""
    cells = [c for k, c in results(file)["sim"][model].items() if int(k.split("/")[2]) in seeds]
    return float(sum(not c["held"] for c in cells)), float(sum(c["sim_time_s"] for c in cells))


def perturbations_compared(a: tuple[dict, str], b: tuple[dict, str]):
    """A against B, each (a domains file's recorded groups, model), paired over A's camera
    perturbations (the clean drives left out): compare's Comparison."""
    from recordings.experiments.compare import paired_difference, runs_units

    kinds = [k for k in a[0] if not k.endswith("/clean")]
    return paired_difference(*(runs_units([rec[k][model] for k in kinds]) for rec, model in (a, b)))


def state_comparisons() -> str:
    """docs/state.md: the paired comparisons it cites, departures per 100 s with their 95% interval
    (a bidil-sim cell lost counts one departure over the seconds it drove)."""
    from recordings.experiments.compare import autonomy_drives, paired_difference, report_drives, runs_units

    light = [f"recipe-e12-colour-light-s{s}" for s in (0, 1, 2)]
    twins = [report_drives(results("recipe-e12-colour-s0")), report_drives(results("recipe-e12-colour-s1")),
             {**autonomy_drives(results("lake-held-out-e12-colour-twin-s2"), "colour_twin_s2"),
              **autonomy_drives(results("jungle-held-out-e12-colour-twin-s2"), "colour_twin_s2")}]
    a, b = [], []
    for file, twin in zip(light, twins):
        ours = report_drives(results(file))
        a += [ours[g] for g in ours if g in twin]
        b += [twin[g] for g in ours if g in twin]
    unseen = [(autonomy("jungle-unseen-driver-e12-colour-light", "colour_light_s0"),
               autonomy("jungle-unseen-driver-e12-colour", "colour_twin_s0")),
              (autonomy("jungle-unseen-driver-e12-colour-s2", "colour_light_s2"),
               autonomy("jungle-unseen-driver-e12-colour-s2", "colour_twin_s2"))]
    unseen += [(r["colour_light"], r["colour_twin"]) for r in
               (results(f"domains-fold-{d}-colour")["recorded"]["jungle-unseen-driver/clean"]
                for d in ("rmunoz78", "7558422012"))]
    lake = results("domains-lake-e12-colour-light")["recorded"]
    seeds, all3 = ("s0", "s1", "s2"), (0, 1, 2)
    sim_light = [sim_unit(f"domains-e12-colour-light-{s}", f"colour_light_{s}", all3) for s in seeds]
    sim_twin = [sim_unit("domains-e12-colour", "colour_twin_s0", all3),
                sim_unit("domains-e12-colour", "colour_twin_s1", all3),
                sim_unit("domains-e12-colour-light-s2", "colour_twin_s2", all3)]
    folds = [d for d in COLOUR_FOLDS if d != "nicholas-necyk"]
    sim_folds = [sim_unit("domains-e12-colour-light-s0", "colour_light_s0")] + [
        sim_unit(f"domains-fold-{d}-colour", "colour_light") for d in folds]
    sim_default = [sim_unit(SHIFTED["domains"], "default")] + [
        sim_unit(FOLDS[d][2] + shifted(d), next(iter(results(FOLDS[d][2] + shifted(d))["sim"]))) for d in folds]
    rows = [
        ("the stage with the light against its twin: the held-out parts", "3 training seeds x 12 recordings",
         paired_difference(runs_units(a), runs_units(b)).brief()),
        ("the same: the unseen jungle drivers",
         "nicholas-necyk at seeds 0 and 2, the rmunoz78 and 7558422012 folds",
         paired_difference(runs_units([x for x, _ in unseen]), runs_units([y for _, y in unseen])).brief()),
        ("the same: bidil-sim's 36 cells", "3 training seeds", paired_difference(sim_light, sim_twin).brief()),
        ("the stage with the light (seed 0) against the shifted default: the lake's six camera perturbations",
         "the 6 perturbations, the held-out parts pooled",
         perturbations_compared((lake, "colour_light_s0"), (results(SHIFTED["domains-lake"])["recorded"], "default"))
         .brief()),
        ("the colour recipe's folds against the shifted default's: bidil-sim's 12 cells, renderer seed 0", "5 folds",
         paired_difference(sim_folds, sim_default).brief()),
        ("the stage fitting its twin half-way (distill 0.5) against the stage: the held-out parts",
         "2 training seeds x 12 recordings",
         reports_compared([(f"recipe-distill-s{k}", f"recipe-e12-colour-light-s{k}") for k in (0, 2)], None)),
        ("the same: the unseen jungle driver", "nicholas-necyk at seeds 0 and 2",
         paired_difference(runs_units([autonomy(f"jungle-unseen-driver-distill-s{k}", f"distill_s{k}") for k in (0, 2)]),
                           runs_units([light for light, _ in unseen[:2]])).brief()),
        ("the same: bidil-sim's 36 cells", "2 training seeds",
         paired_difference([sim_unit(f"domains-distill-s{k}", f"distill_s{k}", all3) for k in (0, 2)],
                           [sim_light[0], sim_light[2]]).brief()),
    ]
    return markdown(["comparison", "units", "departures per 100 s, 95% interval"], [list(row) for row in rows])


def ship_light() -> str:
    """docs/state.md: the default shipped 2026-12-25 against the one it replaced, each measured as
    the default (the jungle on its whole road: the replaced one in the JUNGLE files), paired by log,
    by renderer seed and by perturbation."""
    from recordings.experiments.compare import paired_difference

    rows = []
    for what, file, old in [("lake, the 10 recordings' held-out parts", "lake-held-out", SHIFTED["lake-held-out"]),
                            ("jungle, the 2 recordings' held-out parts", "jungle-held-out", JUNGLE["jungle-held-out"]),
                            ("jungle, nicholas-necyk (no model trained on him)", "jungle-unseen-driver",
                             JUNGLE["jungle-unseen-driver"])]:
        new = NOW[file]
        rows.append([what, seconds(new), cell(autonomy(new, "default")), cell(autonomy(new, "frame_twin")),
                     cell(autonomy(old, "default")), paired_by_log(([new], "default"), ([old], "default"))])
    seeds = (0, 1, 2)
    rows.append(["bidil-sim, 3 tracks x 4 weathers, renderer seeds 0-2 (cells held)", "",
                 held(NOW["domains"], "default", seeds=seeds), held(NOW["domains"], "frame_twin", seeds=seeds),
                 held(SHIFTED["domains"], "default", seeds=seeds),
                 paired_difference([sim_unit(NOW["domains"], "default", (k,)) for k in seeds],
                                   [sim_unit(SHIFTED["domains"], "default", (k,)) for k in seeds]).brief()])
    new, old = (results(f)["recorded"] for f in (NOW["domains-lake"], SHIFTED["domains-lake"]))

    def worst(rec: dict) -> str:
        kind = min((k for k in rec if not k.endswith("/clean")), key=lambda k: rec[k]["default"]["autonomy_pct"])
        return f"{PERTURBATIONS[kind.split('/')[1]]}: {cell(rec[kind]['default'])}"

    rows.append(["lake held-out parts under the six camera perturbations (the worst)", "", worst(new), "-", worst(old),
                 perturbations_compared((new, "default"), (old, "default")).brief()])
    return markdown(["frames (recorded world: every frame, commanded 9 mph, the road rule)", "driven",
                     "the default (2026-12-25)", "its frame twin", SHIFTED_NAME,
                     "the default against it: departures per 100 s, 95% interval"], rows)


def held_out_parts(report: str) -> list[str]:
    """A recipe run's closing report on the lake's and the jungle's held-out parts, as cell() writes them."""
    return [report_cell(report, track) for track in ("lake", "jungle")]


def against_default(report: str) -> list[str]:
    """A recipe run's closing report against the default's, paired by log, on the lake and on the jungle."""
    return [reports_compared([(report, DEFAULT_RUN)], track) for track in ("lake", "jungle")]


def jungle_share() -> str:
    """docs/state.md: the default's recipe with the jungle 0.7 of the draws against the default
    (a half): the held-out parts, the unseen jungle driver, bidil-sim; paired by log against it."""
    new = "recipe-jungle07-s0"
    rows = [["a half (the default)", *held_out_parts(DEFAULT_RUN),
             cell(autonomy(NOW["jungle-unseen-driver"], "default")), held(NOW["domains"], "default", seeds=(0, 1, 2)),
             "", ""],
            ["0.7", *held_out_parts(new), cell(autonomy("jungle-unseen-driver-jungle07", "jungle07")),
             held("domains-jungle07", "jungle07", seeds=(0, 1, 2)), *against_default(new)]]
    return markdown(["the jungle's share of the draws (seed 0)", "lake held-out parts", "jungle held-out parts",
                     "nicholas-necyk (unseen)", "bidil-sim, seeds 0-2", "lake, against the default (per 100 s)",
                     "jungle, against the default"], rows)


def hairpin_tries() -> str:
    """docs/state.md: the default's recipe with one change each for the hairpins (seed 0, nicholas-necyk
    left out): the held-out parts paired by log against the default, the unseen jungle driver by
    the stage and by its DAgger twin."""
    nick, seeds = NOW["jungle-unseen-driver"], (0, 1, 2)
    rows = [["the default", *held_out_parts(DEFAULT_RUN), cell(autonomy(nick, "default")),
             cell(autonomy(nick, "frame_twin")), held(NOW["domains"], "default", seeds=seeds), "", ""],
            ["DAgger: 1,500 frames a drive, 2 epochs (its stage stopped)", "-", "-", "-",
             cell(autonomy("jungle-unseen-driver-dagger-wide-twin", "dagger_wide_twin")), "-", "", ""]]
    for name, label, report, sim in (("dagger-heading25", "heading25", "and the views to +-25 degrees", False),
                                     ("crop40", "crop40", "the crop from row 40", True),  # bidil-sim: this one only
                                     ("frame24", "frame24", "the frame stage 24 epochs", False)):
        file = f"jungle-unseen-driver-{name}"
        rows.append([report, *held_out_parts(f"recipe-{name}-s0"), cell(autonomy(file, label)),
                     cell(autonomy(file, f"{label}_twin")), held(f"domains-{name}", label, seeds=seeds) if sim else "-",
                     *against_default(f"recipe-{name}-s0")])
    return markdown(["the default's recipe, seed 0", "lake held-out parts", "jungle held-out parts",
                     "nicholas-necyk: the stage", "its DAgger twin", "bidil-sim, seeds 0-2",
                     "lake, against the default (per 100 s)",
                     "jungle, against the default"], rows)


SHADOW_TRIES = (  # (row, the run's name in its files; None: the default, training seed), nicholas-necyk left out
    ("the default", None, 0),
    ("a half of the shadows cast (cast_shadow 0.5)", "cast05", 0),
    ("every shadow cast (cast_shadow 1.0)", "cast10", 0),
    ("the input equalised (clahe)", "clahe", 0),
    ("the input equalised gently (clahe = 2.0, its limit)", "clahe2", 0),
    ("the input equalised at a limit between (clahe = 2.5)", "clahe25", 0),
    ("the default", None, 2),
    ("the input equalised (clahe)", "clahe", 2),
    ("the input equalised gently (clahe = 2.0)", "clahe2", 2),
)


def shadow_run(run: str | None, seed: int) -> tuple[str, str, str, str]:
    """A SHADOW_TRIES run's closing report, its nicholas-necyk file, and the stage's and the twin's names there."""
    if run is None:
        return ((DEFAULT_RUN, NOW["jungle-unseen-driver"], "default", "frame_twin") if seed == 0 else
                (f"recipe-e12-colour-light-s{seed}", f"jungle-unseen-driver-e12-colour-s{seed}",
                 f"colour_light_s{seed}", f"colour_twin_s{seed}"))
    return f"recipe-{run}-s{seed}", f"jungle-unseen-driver-{run}" + (f"-s{seed}" if seed else ""), run, f"{run}_twin"


def shadow_tries() -> str:
    """docs/light.md: the default's recipe with cast shadows or CLAHE (nicholas-necyk left out):
    the held-out parts paired by log against the default at the same training seed; on
    nicholas-necyk, the frame stage, the DAgger twin and the stage, and the stage's departures in
    shadow and out of it (shadows*.json, training seed 0: bidil-replay's drives, split by
    recordings.experiments.shadows)."""
    drives = {Path(r["report"]).name: r for f in ("shadows", "shadows-more", "shadows-clahe2") for r in results(f)["reports"]}

    def drive(name: str) -> str:
        return f"{drives[name]['autonomy_pct']:.1f}% ({drives[name]['interventions']})" if name in drives else "-"

    def split(name: str) -> str:
        r = drives.get(name)
        return f"{r['in_shadow']['per_100s']:.1f} / {r['out_of_shadow']['per_100s']:.1f}" if r else "-"

    rows = []
    for label, run, seed in SHADOW_TRIES:
        report, nick, stage, twin = shadow_run(run, seed)
        name = (run or "default") if seed == 0 else ""
        against = ([reports_compared([(report, shadow_run(None, seed)[0])], t) for t in ("lake", "jungle")]
                   if run else ["", ""])
        rows.append([label, seed, *held_out_parts(report), drive(f"{name}-frame"), cell(autonomy(nick, twin)),
                     cell(autonomy(nick, stage)), split(f"{name}-stage"), *against])
    return markdown(["the default's recipe", "training seed", "lake held-out parts", "jungle held-out parts",
                     "nicholas-necyk: the frame stage", "its DAgger twin", "the stage",
                     "the stage's departures per 100 s: in shadow / out", "lake, against the default (per 100 s)",
                     "jungle, against the default"], rows)


def shadow_comparisons() -> str:
    """docs/light.md: CLAHE and cast shadows against the default, paired over training seeds,
    recordings and unseen jungle drivers (departures per 100 s, 95% interval; a bidil-sim cell
    lost counts one departure over the seconds it drove)."""
    from recordings.experiments.compare import paired_difference, runs_units

    def unseen(pairs):
        return paired_difference(runs_units([autonomy(*a) for a, _ in pairs]),
                                 runs_units([autonomy(*b) for _, b in pairs])).brief()

    default = {k: shadow_run(None, k) for k in (0, 2)}
    fold = {d: results(f"domains-fold-{d}-colour")["recorded"]["jungle-unseen-driver/clean"]["colour_light"]
            for d in ("rmunoz78", "7558422012")}
    all3 = (0, 1, 2)
    default_sim = {0: (NOW["domains"], "default"), 2: ("domains-e12-colour-light-s2", "colour_light_s2")}

    def sim_against_default(run: str, sim_seeds: tuple[int, ...]) -> str:
        """`run`'s bidil-sim cells at training seeds `sim_seeds` against the default's, by renderer seed."""
        return paired_difference([sim_unit(f"domains-{run}" + (f"-s{t}" if t else ""), run, (k,))
                                  for t in sim_seeds for k in all3],
                                 [sim_unit(*default_sim[t], (k,)) for t in sim_seeds for k in all3]).brief()

    rows = []
    for run, label, sim_seeds in (("clahe", "clahe", (0,)), ("clahe2", "clahe = 2.0", (0, 2))):
        tried = {k: shadow_run(run, k) for k in (0, 2)}
        rows += [
            (f"{label} against the default: the held-out parts", "2 training seeds x 12 recordings",
             reports_compared([(tried[k][0], default[k][0]) for k in (0, 2)], None)),
            ("the same: the unseen jungle driver", "nicholas-necyk at training seeds 0 and 2",
             unseen([(tried[k][1:3], default[k][1:3]) for k in (0, 2)])),
            (f"the same: bidil-sim's 36 cells (training seed{'s' * (len(sim_seeds) > 1)} "
             f"{' and '.join(map(str, sim_seeds))})",
             "renderer seeds 0 to 2" + (" at each" if len(sim_seeds) > 1 else ""),
             sim_against_default(run, sim_seeds))]
    rows.append(("clahe = 2.5 against the default (seed 0): bidil-sim's 36 cells", "renderer seeds 0 to 2",
                 sim_against_default("clahe25", (0,))))
    rows.append(("clahe = 2.0 against the default (seed 0): the lake's held-out parts under camera perturbations",
                 "the six perturbations",
                 perturbations_compared((results("domains-lake-clahe2")["recorded"], "clahe2"),
                                        (results("domains-lake-e12-colour-light")["recorded"], "colour_light_s0")).brief()))
    rows.append(("clahe = 2.0 against the default (seed 0): the unseen jungle drivers",
                 "nicholas-necyk and the rmunoz78 and 7558422012 folds",
                 paired_difference(runs_units([autonomy("jungle-unseen-driver-clahe2", "clahe2")]
                                              + [autonomy(f"jungle-unseen-driver-{d}-clahe2", "clahe2") for d in fold]),
                                   runs_units([autonomy(*default[0][1:3]), *fold.values()])).brief()))
    rows += [
        ("a half of the shadows cast against the default (seed 0): the held-out parts", "12 recordings",
         reports_compared([("recipe-cast05-s0", DEFAULT_RUN)], None)),
        ("the same: the unseen jungle drivers", "nicholas-necyk, the rmunoz78 fold",
         paired_difference(runs_units([autonomy("jungle-unseen-driver-cast05", "cast05"),
                                       autonomy("jungle-unseen-driver-rmunoz78-cast05", "cast05")]),
                           runs_units([autonomy(*default[0][1:3]), fold["rmunoz78"]])).brief()),
    ]
    return markdown(["comparison", "units", "departures per 100 s, 95% interval"], [list(row) for row in rows])


TABLES = {
    "readme-default": readme_default,
    "ship-light": ship_light,
    "hairpin-tries": hairpin_tries,
    "shadow-tries": shadow_tries,
    "shadow-comparisons": shadow_comparisons,
    "jungle-judged-again": jungle_judged_again,
    "domains-cells": domains_cells,
    "domains-perturbations": domains_perturbations,
    "lake-perturbations": lake_perturbations,
    "ablation": ablation,
    "ladder": ladder,
    "smoothing": smoothing,
    "folds": folds,
    "folds-lake-perturbations": folds_lake_perturbations,
    "darkness": darkness,
    "shift-folds": shift_folds,
    "shift-lake-perturbations": shift_lake_perturbations,
    "ceiling": ceiling,
    "public-lake": lambda: public_recordings("lake"),
    "public-jungle": lambda: public_recordings("jungle"),
    "world-validation-panel": world_validation_panel,
    "world-validation-checks": world_validation_checks,
    "road-half-widths": road_half_widths,
    "camera-geometry": camera_geometry,
    "camera-photometric": camera_photometric,
    "centre-lines": centre_lines,
    "jungle-whole-road": jungle_whole_road,
    "frame-heads": frame_heads,
    "architectures": architectures,
    "sharp-steering": sharp_steering,
    "frame-rates-e12": lambda: frame_rates("frame-rates-e12"),
    "frame-rates-light": lambda: frame_rates("frame-rates-light"),
    "jungle-share": jungle_share,
    "e12-seeds": e12_seeds,
    "stage-variants": stage_variants,
    "colour-folds": colour_folds,
    "state-comparisons": state_comparisons,
}


def printed(name: str) -> str:
    """printed:FILE:K: the K-th Markdown table of a bench's --json file, as it printed it, and the
    line that names the command, the date, the commit and the machine that printed it."""
    _, file, k = name.split(":")
    r = results(file)
    table = r["tables"][int(k)]
    return (markdown(table["head"], table["rows"])
            + f"\n`{r['command']}`: {r['date']} at {r['commit']}, {r['machine']}.\n")


def render(name: str) -> str:
    if name.startswith("printed:"):
        return printed(name)
    if name not in TABLES:
        raise KeyError(f"no generated table {name!r} (known: {', '.join(TABLES)}, printed:FILE:K)")
    return TABLES[name]()


def regenerate(text: str) -> tuple[str, list[str]]:
    """`text` with every generated table replaced by what its files give; the names that changed."""
    changed = []

    def one(m: re.Match) -> str:
        name = m.group(2)
        new = render(name)
        if new != m.group(3):
            changed.append(name)
        return m.group(1) + new + m.group(4)

    return BLOCK.sub(one, text), changed


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m recordings.experiments.tables", description=__doc__.splitlines()[0])
    p.add_argument("--write", action="store_true", help="rewrite the tables that differ")
    a = p.parse_args(argv)
    stale = []
    for page in PAGES:
        text = page.read_text()
        new, changed = regenerate(text)
        stale += [f"{page.relative_to(REPO)}: {name}" for name in changed]
        if a.write and changed:
            page.write_text(new)
    for line in stale:
        print(("rewritten: " if a.write else "differs from its files: ") + line)
    return 0 if a.write or not stale else 1


if __name__ == "__main__":
    sys.exit(main())
