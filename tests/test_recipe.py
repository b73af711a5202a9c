"""bidil-train --recipe (recordings/recipe.py): the shipped recipe's every stage in one command,
refusing what it cannot use before any stage, and resuming a stopped run to the same model."""

from __future__ import annotations

import json
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from models.checkpoint import read_record
from models.recovery import HEADING_DEG
from recordings.recipe import train_main  # the console script bidil-train, in process
from recordings.recipe import OPTIONAL, SETTINGS, STAGES, load_recipe
from tests.conftest import ROOT, SAMPLE, run_main

# the default recipe's stages at a budget a test can run in seconds on the 150-frame sample
TINY = """arch = "cnn_dncp_v2"
seed = 0
smooth_s = 1.5
val_frac = 0.2
jungle_share = 0.5
[frame]
epochs = 4
max_items = 96
lr = 3e-4
recovery_mph = 0
recovery_heading_deg = 20
crop_top = 40
clahe = 2.0
brightness_shift = 0.1
colour_gain = 0.2
cast_shadow = 0.5
[dagger]
rounds = 1
frames = 20
epochs = 1
max_items = 16
val_frames = 20
[stateful]
epochs = 2
lr = 1e-3
seq_len = 4
carry = 2
rounds = 1
drive_frames = 20
colour_gain = 0.2
cast_shadow = 0.5
distill = 0.5
[end_to_end]
epochs = 2
frames = 32
lr = 1e-4
seq_len = 4
carry = 2
[report]
frames = 0
"""


@pytest.fixture
def tiny(tmp_path) -> Path:
    path = tmp_path / "tiny.toml"
    path.write_text(TINY)
    return path


def recording_like_sample(dst: Path, edit, images: bool = True) -> Path:
    """A copy of the sample recording with its CSV rows passed through `edit` (a list of rows ->
    rows, each a list of 7 strings); `images` False: without its IMG folder."""
    shutil.copytree(SAMPLE, dst)
    if not images:
        shutil.rmtree(dst / "IMG")
    rows = [line.split(",") for line in (dst / "driving_log.csv").read_text().splitlines()]
    (dst / "driving_log.csv").write_text("\n".join(",".join(r) for r in edit(rows)) + "\n")
    return dst


def test_the_default_recipe_file_holds_every_setting_and_is_what_the_shipped_default_was_made_with(tmp_path):
    recipe = load_recipe("default")
    assert recipe.file == "models/recipes/default.toml"
    assert set(recipe.settings) == set(SETTINGS) - {"end_to_end"}  # every stage but the end-to-end fine-tune
    assert {t: set(recipe.settings[t]) - set(OPTIONAL.get(t, {})) for t in recipe.settings} == {
        t: SETTINGS[t] for t in recipe.settings}
    assert recipe["frame"]["brightness_shift"] == 0.2  # an optional setting the default sets
    text = (ROOT / recipe.file).read_text()
    unshifted_text = "\n".join(x for x in text.splitlines() if not x.startswith("brightness_shift"))
    (tmp_path / "unshifted.toml").write_text(unshifted_text)
    unshifted = load_recipe(str(tmp_path / "unshifted.toml"))  # an optional setting left out reads as its value there
    assert "brightness_shift" not in unshifted.settings["frame"] and unshifted["frame"]["brightness_shift"] == 0.0
    prov = read_record(ROOT / "models" / "pretrained" / "cnn_dncp_v2.pt")["provenance"]
    assert prov["recipe_file"]["settings"] == recipe.settings  # made with these settings (from a copy of the file or it)
    s = recipe.settings
    e2e = prov if "end_to_end" in s else None  # the whole network fine-tuned end to end, where the recipe has the stage
    stage = prov["init"]["provenance"] if e2e else prov  # the stateful stage's own round
    stage0 = stage["init"]["provenance"]            # the stage's round 0, over the DAgger twin
    twin = stage0["init"]["provenance"]  # the DAgger twin: the kept round's fine-tune over the frame stage, or,
    kept = "init" in twin                # where no round beat it (round 0 kept), the frame stage itself
    frame = twin["init"]["provenance"] if kept else twin
    assert frame["source"] == "bidil-train --recipe frame"
    assert (frame["epochs"], frame["max_items"], frame["lr"], frame["recovery"], frame["smooth_s"],
            frame.get("recovery_mph", 0), frame.get("brightness_shift", 0), frame.get("colour_gain", 0),
            frame.get("recovery_heading_deg", HEADING_DEG)) == (
        s["frame"]["epochs"], s["frame"]["max_items"], s["frame"]["lr"], True, s[""]["smooth_s"],
        s["frame"]["recovery_mph"], recipe["frame"]["brightness_shift"], recipe["frame"]["colour_gain"],
        recipe["frame"]["recovery_heading_deg"])
    assert not kept or (twin["epochs"], twin["max_items"]) == (s["dagger"]["epochs"], s["dagger"]["max_items"])
    assert (stage0["epochs"], stage0["lr"], stage0["seq_len"], stage0["carry"]) == (
        s["stateful"]["epochs"], s["stateful"]["lr"], s["stateful"]["seq_len"], s["stateful"]["carry"])
    assert (stage0.get("brightness_shift", 0), stage0.get("colour_gain", 0)) == (
        recipe["stateful"]["brightness_shift"], recipe["stateful"]["colour_gain"])  # the light the NCPs read
    assert stage["epochs"] == s["stateful"]["epochs"] // 2  # its own round: half the epochs
    if e2e:
        assert (e2e["epochs"], e2e["lr"], e2e["seq_len"], e2e["carry"]) == (
            s["end_to_end"]["epochs"], s["end_to_end"]["lr"], s["end_to_end"]["seq_len"], s["end_to_end"]["carry"])
        assert e2e["max_items"] * e2e["seq_len"] * e2e["carry"] == pytest.approx(s["end_to_end"]["frames"], rel=0.01)


def test_a_recording_or_recipe_it_cannot_use_is_refused_before_any_stage(tmp_path, tiny, capsys):
    out = tmp_path / "m.pt"
    cases = {
        "no images": recording_like_sample(tmp_path / "noimg", lambda rows: rows, images=False),
        "1 frame(s) with images": recording_like_sample(tmp_path / "one", lambda rows: rows[:1]),
        "no steering": recording_like_sample(tmp_path / "flat", lambda rows: [[*r[:3], "0", *r[4:]] for r in rows]),
        "lack a left or right image": recording_like_sample(tmp_path / "sides", lambda rows: [[r[0], "", "", *r[3:]]
                                                                                             for r in rows]),
        "stands still": recording_like_sample(tmp_path / "still", lambda rows: [[*r[:6], "0"] for r in rows]),
    }
    cases["give the recording's folder"] = SAMPLE / "driving_log.csv"
    for why, log in cases.items():
        code, err = run_main(train_main, [str(SAMPLE), str(log), "--recipe", str(tiny), "--out", str(out)], capsys)
        assert code == 2 and why in err and str(log) in err, (why, err)
    bad = tmp_path / "bad.toml"
    bad.write_text(TINY.replace("lr = 3e-4", "lr = 3e-4\nlearning_rate = 1"))
    for recipe, why in (("nonesuch", "no recipe 'nonesuch'"), (str(bad), "unknown: learning_rate")):
        code, err = run_main(train_main, [str(SAMPLE), "--recipe", recipe, "--out", str(out)], capsys)
        assert code == 2 and why in err, err
    gap = tmp_path / "gap.toml"  # the end-to-end stage without the stateful one it starts from
    gap.write_text(TINY.split("[stateful]")[0] + "[end_to_end]" + TINY.split("[end_to_end]")[1])
    code, err = run_main(train_main, [str(SAMPLE), "--recipe", str(gap), "--out", str(out)], capsys)
    assert code == 2 and "the first ones of frame, dagger, stateful, end_to_end" in err and "it has frame, dagger, " \
        "end_to_end" in err, err
    code, err = run_main(train_main, ["--recipe", str(tiny), "--out", str(out)], capsys)
    assert code == 2 and "no recordings" in err
    out.write_bytes(b"mine")
    code, err = run_main(train_main, [str(SAMPLE), "--recipe", str(tiny), "--out", str(out)], capsys)
    assert code == 2 and "exists" in err and out.read_bytes() == b"mine"  # nothing overwritten without --force
    work = tmp_path / "w"
    work.mkdir()
    (work / "recipe.json").write_text(json.dumps({"recipe": "another"}))
    code, err = run_main(train_main, [str(SAMPLE), "--recipe", str(tiny), "--out", str(tmp_path / "n.pt"),
                                      "--work", str(work)], capsys)
    assert code == 2 and "other settings" in err and not (tmp_path / "n.pt").exists()
    assert [p for p in tmp_path.rglob("*.pt")] == [out]  # no stage ran


def test_a_recipe_without_the_stateful_tables_ends_at_its_dagger_round_a_frame_model(tmp_path, capsys):
    path = tmp_path / "frame_only.toml"
    path.write_text(TINY.split("[stateful]")[0] + "[report]" + TINY.split("[report]")[1])
    recipe = load_recipe(str(path))
    assert recipe.stages == ("frame", "dagger") and recipe.run_len == 1
    out = tmp_path / "m.pt"
    train_main([str(SAMPLE), "--recipe", str(path), "--out", str(out)])
    err = capsys.readouterr().err
    assert "stage 2/2: dagger done in" in err and "stateful" not in err
    record = read_record(out)
    assert record["time_unit"] == "frame"  # served every frame from the zero state
    assert record["provenance"]["recipe_file"]["settings"] == recipe.settings
    assert sorted(json.loads((tmp_path / "m.work" / "stages.json").read_text())) == ["dagger", "frame"]
    assert json.loads(out.with_suffix(".report.json").read_text())["stages"].keys() == {"frame", "dagger"}


def recipe_command(tiny: Path, out: Path) -> list[str]:
    return [str(Path(sys.executable).parent / "bidil-train"), str(SAMPLE), "--recipe", str(tiny), "--out", str(out)]


def interrupt_when(cmd: list[str], ready, timeout_s: float = 300) -> subprocess.CompletedProcess:
    """Run `cmd` and press Ctrl-C (SIGINT) as soon as `ready()` holds."""
    # SIGINT as a terminal gives it, even where this process inherited it ignored (a background job)
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    t0 = time.monotonic()
    while proc.poll() is None and not ready() and time.monotonic() - t0 < timeout_s:
        time.sleep(0.02)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    return subprocess.CompletedProcess(cmd, proc.returncode, out, err)


def metrics_rows(path: Path) -> int:
    return max(0, len(path.read_text().splitlines()) - 1) if path.exists() else 0


def stages_done(work: Path) -> list[str]:
    try:
        return list(json.loads((work / "stages.json").read_text()))
    except (OSError, ValueError):
        return []


@pytest.mark.slow
def test_the_recipe_stopped_mid_stage_and_between_stages_resumes_to_the_uninterrupted_model(tmp_path, tiny):
    whole = tmp_path / "whole.pt"
    r = subprocess.run(recipe_command(tiny, whole), cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    for k, name in enumerate(STAGES, 1):  # a line when each stage ends, with its figure
        assert f"stage {k}/{len(STAGES)}: {name} done in" in r.stderr
    first = r.stderr.split("stage 1/4: frame\n")[1].split("stage 1/4: frame done")[0]
    assert re.search(r"frame: epoch 4/4: .*\[\d\d:\d\d<\d\d:\d\d", first)  # one bar for the stage, its ETA after <
    report = json.loads(whole.with_suffix(".report.json").read_text())
    (row,) = report["rows"]
    assert row["recording"] == str(SAMPLE) and row["track"] == "lake" and row["seconds"] > 0
    assert 0 <= row["autonomy_pct"] <= 100 and row["expert_autonomy_pct"] == 100.0 and row["skill_pct"] < 100
    assert "| recordings/sample |" in r.stdout or f"| {SAMPLE} |" in r.stdout
    prov = read_record(whole)["provenance"]
    frame = read_record(whole.with_suffix(".work") / "frame.pt")["provenance"]
    assert (frame["brightness_shift"], frame["recovery_heading_deg"], frame["crop_top"], frame["cast_shadow"]) == (
        0.1, 20, 40, 0.5)
    assert frame["clahe"] == 2.0  # the contrast limit
    # every stage after it crops and equalises as it did, at its limit
    final = read_record(whole)["preprocess"]
    assert final["rows"] == [40, -25] and final["equalize"] == "clahe" and final["clahe_clip"] == 2.0
    dagger = read_record(whole.with_suffix(".work") / "dagger" / "model.pt")["provenance"]
    assert (dagger["colour_gain"], dagger["recovery_heading_deg"], dagger["cast_shadow"]) == (0.2, 20, 0.5)  # as the stage's
    lit = read_record(whole.with_suffix(".work") / "stateful_r0.pt")["provenance"]  # the NCPs read the light too
    assert (lit["colour_gain"], lit["brightness_shift"], lit["light_p"], lit["cast_shadow"]) == (0.2, 0, 0.6, 0.5)
    twin = str(whole.with_suffix(".work") / "dagger" / "model.pt")  # every round of the stage fits the twin's steering
    own = read_record(whole.with_suffix(".work") / "stateful_r1.pt")["provenance"]
    assert (lit["distill"], lit["teacher"], own["distill"], own["teacher"]) == (0.5, twin, 0.5, twin)
    assert prov["recipe_file"]["file"] == str(tiny.resolve()) and prov["recipe_file"]["settings"] == load_recipe(
        str(tiny)).settings

    cut = tmp_path / "cut.pt"
    work = cut.with_suffix(".work")
    r = interrupt_when(recipe_command(tiny, cut), lambda: metrics_rows(work / "frame.metrics.csv") >= 1)
    assert r.returncode == 130 and "interrupted" in r.stderr, r.stderr[-2000:]
    assert stages_done(work) == [] and not cut.exists()  # stopped inside the frame stage, after an epoch
    r = interrupt_when(recipe_command(tiny, cut), lambda: "dagger" in stages_done(work))
    assert r.returncode == 130, r.stderr[-2000:]
    assert "epoch 1/4" not in r.stderr  # went on from the frame stage's last finished epoch
    assert stages_done(work)[:2] == ["frame", "dagger"] and "end_to_end" not in stages_done(work)
    r = subprocess.run(recipe_command(tiny, cut), cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0 and "resuming" in r.stderr and "stage 1/4: frame\n" not in r.stderr, r.stderr[-2000:]
    a, b = read_record(whole)["state_dict"], read_record(cut)["state_dict"]
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)  # the same model, bit for bit
    assert json.loads(cut.with_suffix(".report.json").read_text())["rows"] == report["rows"]
