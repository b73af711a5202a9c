"""DAgger rounds (recordings/dagger.py): the frames a model reaches closed loop, labelled with the
steering back to the recorded path, and trained on by bidil-train --on-policy."""

import json

import numpy as np
import pytest

from models.checkpoint import read_record
from models.train import main as train_main  # bidil-train, in process, for its refusals
from recordings.dagger import Source, collect, drive_and_label, run_dagger, training_world
from recordings.dagger import main as dagger_main  # the console script bidil-dagger, in process
from recordings.expert import smoothed_steering
from recordings.logs.driving_log import read_driving_log
from recordings.replay import drive_server
from tests.conftest import SAMPLE, UDACITY, need, run_cli, run_main


def test_a_drive_writes_every_frame_it_sent_with_labels_back_to_the_path(tmp_path, model_file):
    world = training_world(Source(SAMPLE), "recorded", 60, np.random.default_rng(0))
    with drive_server([str(model_file), "--fixed-dt", f"{1 / world.fps:.6f}", "--threads", "1"]) as server:
        summary = drive_and_label(world, server.url, tmp_path / "drive")
    log = read_driving_log(tmp_path / "drive")
    model_rows = [r for r in world.rows if not r.human]  # the human's takeovers are not written
    assert summary["written"] == len(log.frames) == len(model_rows) and summary["frames"] == len(world.rows) <= 60
    assert 20 <= len(log.frames) and log.frames[0].center.read_bytes()[:2] == b"\xff\xd8"  # as the server got them
    base = smoothed_steering(world.todo)
    checked = 0
    for k, row in enumerate(model_rows):
        if row.frame == 0:
            continue
        before = world.rows[row.frame - 1]  # the pose the frame was seen from (unless the car was put back)
        j = row.row
        ahead = max(6.0, 2.0 * float(world.path.speed[j]))  # models.recovery's lookahead
        drift = before.offset_m + ahead * np.sin(np.radians(before.heading_deg))  # where it would be, m left
        if before.intervention or before.human or abs(drift) < 0.3:
            continue
        correction = log.frames[k].steering - base[j]
        assert np.sign(correction) == np.sign(drift), (k, correction, drift)  # heading left of it: steer right
        checked += 1
    assert checked >= 3  # the untrained model wanders: there are frames to check
    # at zero deviation a label is the human's smoothed steering
    still = training_world(Source(SAMPLE), "recorded", 5, np.random.default_rng(1))
    with drive_server([str(model_file), "--threads", "1"]) as server:
        drive_and_label(still, server.url, tmp_path / "still")
    first = read_driving_log(tmp_path / "still").frames[0]
    assert first.steering == pytest.approx(smoothed_steering(still.todo)[0], abs=1e-6)


@pytest.mark.slow
def test_bidil_train_trains_on_the_on_policy_drives_in_full_frames_or_windows(tmp_path, model_file, capsys):
    runs = collect(model_file, [Source(SAMPLE)], tmp_path / "round-1", 30, seed=0, speed_modes=("server",),
                   progress=False)
    assert len(runs) == 1 and 0 < runs[0]["written"] <= 30
    out = tmp_path / "m.pt"
    r = run_cli("bidil-train", str(SAMPLE), "--arch", "cnn_dncp_v2", "--out", str(out), "--epochs", "1",
                "--max-items", "20", "--on-policy", runs[0]["dir"], timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    assert f"{120 + runs[0]['written']} train / 30 val items" in r.stderr  # 80% of the sample's rows, plus all driven
    assert read_record(out)["provenance"]["on_policy"] == [runs[0]["dir"]]
    capsys.readouterr()
    train_main([str(SAMPLE), "--arch", "cnn_dncp_v2", "--out", str(tmp_path / "s.pt"), "--mode", "sequence",
                "--seq-len", "4", "--epochs", "1", "--max-items", "5", "--init", str(out),
                "--on-policy", runs[0]["dir"]])
    err = capsys.readouterr().err  # the whole network on windows of the recordings and of the drive:
    assert f"{117 + runs[0]['written'] - 3} train / 7 val items" in err  # every 4-frame window; val: 30 rows / 4
    assert read_record(tmp_path / "s.pt")["provenance"]["on_policy"] == [runs[0]["dir"]]


@pytest.mark.slow
def test_bidil_dagger_keeps_the_best_round_then_resumes_and_keeps_the_last(tmp_path, model_file, capsys):
    """The console script drives one round and keeps the best; its main, in this process, goes on
    from those rounds to round 2 with --keep last."""
    out = tmp_path / "dagger"
    args = [str(SAMPLE), "--init", str(model_file), "--out", str(out), "--frames", "20", "--eval-frames", "20",
            "--max-items", "10"]
    r = run_cli("bidil-dagger", *args, "--rounds", "1", timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    result = json.loads((out / "rounds.json").read_text())
    rounds = result["rounds"]
    assert result["keep"] == "best" and [x["round"] for x in rounds] == [0, 1]
    assert 0 < rounds[1]["on_policy_frames"] <= 40  # 2 speeds x 20
    assert (out / "model.pt").is_file() and (out / "rounds.png").is_file()
    best = rounds[result["best_round"]]
    assert best["held_out_frames"]["autonomy_pct"] == max(x["held_out_frames"]["autonomy_pct"] for x in rounds)
    code, err = run_main(dagger_main, args, capsys)
    assert code == 2 and "not empty" in err
    code, err = run_main(dagger_main, [*args[:3], "--out", str(tmp_path / "j"), "--jungle-share", "0.5"], capsys)
    assert code == 2 and "'jungle' needs recordings on it" in err and not (tmp_path / "j").exists()
    (out / "round-2").mkdir()
    (out / "round-2" / "cut-short").write_text("")  # a round that did not finish
    dagger_main([*args, "--keep", "last", "--rounds", "2", "--resume"])
    assert "resuming" in capsys.readouterr().err and not (out / "round-2" / "cut-short").exists()
    result = json.loads((out / "rounds.json").read_text())
    assert result["keep"] == "last" and [x["round"] for x in result["rounds"]] == [0, 1, 2] and result["best_round"] == 2
    assert (out / "model.pt").read_bytes() == (out / "round-2" / "model.pt").read_bytes()
    trained_on = read_record(out / "round-2" / "model.pt")["provenance"]["on_policy"]
    assert {d["dir"] for d in result["rounds"][1]["drives"] if d["written"]} <= set(trained_on)  # round 1's drives too
    other = tmp_path / "other.pt"
    other.write_bytes(model_file.read_bytes())
    code, err = run_main(dagger_main, [*args[:2], str(other), *args[3:], "--rounds", "3", "--resume"], capsys)
    assert code == 2 and "holds rounds from" in err
    with pytest.raises(FileExistsError, match="resume with their --jungle-share"):  # a round's weights, changed
        run_dagger(model_file, [Source(SAMPLE)], out, 3, 20, resume=True, log_weights={str(SAMPLE): 2.0})
    assert json.loads((out / "rounds.json").read_text())["log_weights"] is None


def test_a_round_fine_tunes_with_the_recipe_its_init_names(tmp_path):
    from models.train import train
    from models.training_run import TrainConfig
    from recordings.dagger import fine_tune

    init = train(TrainConfig(logs=[str(SAMPLE)], arch="cnn", out=str(tmp_path / "init.pt"), epochs=1, max_items=20,
                             smooth_s=1.5, recovery=True, recovery_mph=9.0, balance=0.5, lr=3e-4, brightness_shift=0.2,
                             colour_gain=0.25, progress=False))
    out = fine_tune(init, [SAMPLE], {}, tmp_path / "round.pt", epochs=1, max_items=20, seed=0)
    prov = read_record(out)["provenance"]
    assert (prov["balance"], prov["recovery"], prov["recovery_mph"], prov["smooth_s"], prov["lr"],
            prov["brightness_shift"], prov["colour_gain"]) == (0.5, True, 9.0, 1.5, 3e-4, 0.2, 0.25)


def test_a_round_weighs_a_recording_and_its_drives_as_its_init_did(tmp_path):
    import shutil

    from models.train import train
    from models.training_run import TrainConfig
    from recordings.dagger import fine_tune

    drive = tmp_path / "drive"  # stands in for a drive of SAMPLE: a log of frames with their labels
    shutil.copytree(SAMPLE, drive)
    init = train(TrainConfig(logs=[str(SAMPLE)], arch="cnn", out=str(tmp_path / "init.pt"), epochs=1, max_items=20,
                             log_weights={str(SAMPLE): 4.0}, progress=False))
    out = fine_tune(init, [SAMPLE], {drive: SAMPLE}, tmp_path / "round.pt", epochs=1, max_items=20, seed=0)
    assert read_record(out)["provenance"]["log_weights"] == {str(SAMPLE): 4.0, str(drive): 4.0}
    out = fine_tune(init, [SAMPLE], {drive: SAMPLE}, tmp_path / "reweighed.pt", epochs=1, max_items=20, seed=0,
                    log_weights={str(SAMPLE): 1.5})  # a round's own share (bidil-dagger --jungle-share)
    assert read_record(out)["provenance"]["log_weights"] == {str(SAMPLE): 1.5, str(drive): 1.5}


@pytest.mark.parametrize("module, bad_options", [
    ("closed_loop_lodo", ((["--carry", "0"], "--carry"), (["--seq-len", "0"], "--seq-len"),
                          (["--jungle-share", "1"], "--jungle-share"), (["--min-tau", "-1"], "--min-tau"),
                          (["--fps", "15", "0"], "--fps"), (["--round-jungle-share", "0"], "--round-jungle-share"),
                          (["--recovery-mph", "-9"], "--recovery-mph"),
                          (["--recovery-heading-deg", "0"], "--recovery-heading-deg"),
                          (["--smooth-s", "-1"], "--smooth-s"), (["--max-frame-step", "1"], "--max-frame-step"),
                          (["--ncp-scale", "0"], "--ncp-scale"), (["--stage-rounds", "0"], "--stage-rounds"))),
    ("stateful_closed_loop", ((["--carry", "0"], "--carry"), (["--epochs", "0"], "--epochs"),
                              (["--min-tau", "-0.1"], "--min-tau"))),
])
def test_the_experiments_refuse_bad_options_before_they_train(tmp_path, capsys, module, bad_options):
    import importlib

    main = importlib.import_module(f"recordings.experiments.{module}").main
    for bad, says in bad_options:
        with pytest.raises(SystemExit):
            main(["--work", str(tmp_path / "w"), *bad])
        assert says in capsys.readouterr().err
    assert not (tmp_path / "w").exists()


def test_the_lodo_frame_rates_drive_the_same_simulated_time():
    from models.defaults import DEFAULT_MODEL
    from recordings.experiments.closed_loop_lodo import evaluate_fps

    slow, fast = (evaluate_fps(DEFAULT_MODEL, SAMPLE, "lake", 30, fps) for fps in (10, 30))
    assert (slow["frames"], fast["frames"]) == (20, 60)  # 30 frames at 15 fps: 2 simulated seconds
    assert slow["elapsed_s"] == fast["elapsed_s"] == 2.0


def test_the_lodo_conditions_drive_irregular_frames_over_the_same_time_and_a_noisy_camera():
    from models.defaults import DEFAULT_MODEL
    from recordings.experiments.closed_loop_lodo import closed_loop, evaluate_condition

    gaps = evaluate_condition(DEFAULT_MODEL, SAMPLE, "lake", 100, "gaps 2-8")
    assert gaps["frames"] == 20  # 100 frames at 15 fps, each 2 to 8 periods apart: a fifth of them
    assert 20 * 2 / 15 < gaps["elapsed_s"] < 20 * 8 / 15 and gaps["elapsed_s"] != pytest.approx(20 / 15, abs=0.5)
    clean, noisy = closed_loop(DEFAULT_MODEL, SAMPLE, "lake", 30), evaluate_condition(DEFAULT_MODEL, SAMPLE, "lake",
                                                                                      30, "gaussian:0.1")
    assert noisy["frames"] == clean["frames"] == 30
    assert noisy["steering_change_per_s"] != clean["steering_change_per_s"]  # the server saw other frames


def test_the_lodo_scores_the_recorded_speed_over_the_same_rows():
    from models.defaults import DEFAULT_MODEL
    from recordings.experiments.closed_loop_lodo import evaluate, evaluate_recorded

    log = need(UDACITY / "lake_recover")
    rows = read_driving_log(log).frames[:40]
    recorded, server = evaluate_recorded(DEFAULT_MODEL, log, "lake", 40), evaluate(DEFAULT_MODEL, log, "lake", 40)
    assert recorded["frames"] == server["frames"] == 40  # one frame per row at the recorded speed
    assert recorded["mean_speed_mph"] == pytest.approx(np.mean([f.speed_mph for f in rows]), abs=0.5)
    assert recorded["mean_speed_mph"] > 15 and server["mean_speed_mph"] < 10  # the driver's 20 mph, the server's 9


def test_the_lodo_scores_only_the_frame_rates_a_result_lacks(tmp_path, monkeypatch):
    from pathlib import Path

    import recordings.experiments.closed_loop_lodo as lodo

    asked = []
    monkeypatch.setattr(lodo, "evaluate_fps", lambda model, log, track, frames, fps: asked.append((model, fps)) or
                        {"autonomy_pct": 90.0, "interventions": 1})
    results = {"H|stateful|0": {"file": "m.pt", "fps": {"10": {"autonomy_pct": 80.0, "interventions": 2}}},
               "H|dagger|0": {}}  # scored before results kept the model's file
    out = tmp_path / "results.json"
    lodo.add_conditions(results, "H|stateful|0", Path("log"), "jungle", 2000, out, [10.0, 30.0])
    assert asked == [(Path("m.pt"), 30.0)]
    assert results["H|stateful|0"]["fps"]["10"]["interventions"] == 2
    assert json.loads(out.read_text())["H|stateful|0"] == results["H|stateful|0"]
    monkeypatch.setattr(lodo, "evaluate_recorded", lambda model, log, track, frames: asked.append((model, "recorded"))
                        or {"autonomy_pct": 75.0, "interventions": 3})
    monkeypatch.setattr(lodo, "evaluate_condition", lambda model, log, track, frames, condition:
                        asked.append((model, condition)) or {"autonomy_pct": 60.0, "interventions": 4})
    for _ in range(2):  # the second time: nothing left to score
        lodo.add_conditions(results, "H|stateful|0", Path("log"), "jungle", 2000, out, [10.0, 30.0], recorded=True,
                            conditions=["blur:2"])
    assert asked == [(Path("m.pt"), 30.0), (Path("m.pt"), "recorded"), (Path("m.pt"), "blur:2")]
    kept = json.loads(out.read_text())["H|stateful|0"]
    assert kept["recorded_speed"]["interventions"] == 3 and kept["conditions"]["blur:2"]["interventions"] == 4
    row = {**results["H|stateful|0"], "held_out": "H", "recipe": "stateful", "seed": 0}
    table = lodo.markdown_conditions({"H|stateful|0": row}, ["H"], ["stateful"], [10.0, 30.0], recorded=True,
                                     conditions=["blur:2", "gaps 2-8"])
    assert "| recorded speed | blur:2 | gaps 2-8 |" in table
    assert "| H | stateful | 0 | 80.0% (2) | 90.0% (1) | 75.0% (3) | 60.0% (4) | - |" in table
    with pytest.raises(SystemExit, match="new --work"):
        lodo.add_conditions(results, "H|dagger|0", Path("log"), "jungle", 2000, out, [10.0])
    other = {"O|recovery|0": {"autonomy_pct": 70.0}}  # another fold's run into the same --work, started before
    lodo.save_result(out, other, "O|recovery|0")
    assert set(json.loads(out.read_text())) == {"H|stateful|0", "O|recovery|0"} == set(other)


def test_the_lodo_reuses_a_result_only_under_the_options_it_was_made_with(tmp_path, monkeypatch, capsys):
    import recordings.experiments.closed_loop_lodo as lodo

    monkeypatch.setattr(lodo, "training_recordings", lambda: {"H": (SAMPLE, "lake"), "L": (SAMPLE, "lake"),
                                                                 "J": (SAMPLE, "jungle")})
    monkeypatch.setattr(lodo, "train_recipe", lambda *a, **k: pytest.fail("a kept result was trained again"))
    work = tmp_path / "w"
    work.mkdir()
    options = {"epochs": 6, "max_items": 15000, "balance": 0.0, "jungle_share": 0.5, "eval_frames": 2000,
               "recovery_mph": 0.0, "recovery_heading_deg": 10.0}
    kept = {"held_out": "H", "track": "lake", "recipe": "recovery", "seed": 0, "file": "m.pt", "autonomy_pct": 97.5,
            "skill_pct": 30.0, "options": options}
    (work / "results.json").write_text(json.dumps({"H|recovery|0": kept}))
    same = ["--work", str(work), "--hold-out", "H", "--recipes", "recovery", "--epochs", "6", "--max-items", "15000",
            "--jungle-share", "0.5", "--dagger-rounds", "1"]  # the rounds are not the recovery model's options
    lodo.main(same)
    assert "97.5%" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        lodo.main([*same, "--jungle-share", "0.7"])
    assert "made with --jungle-share 0.5: give the same, or a new --work" in capsys.readouterr().err
    with pytest.raises(SystemExit):  # an option newer than the result: it was made at the option's default
        lodo.main([*same, "--smooth-s", "0.5"])
    assert "made with --smooth-s 1.5: give the same" in capsys.readouterr().err

    def weighed_otherwise(*args, **kwargs):
        raise FileExistsError("DIR's rounds weighed the recordings {...}: resume with their --jungle-share")

    monkeypatch.setattr(lodo, "train_recipe", lambda *a, **k: tmp_path / "recovery.pt")
    monkeypatch.setattr("recordings.dagger.run_dagger", weighed_otherwise)
    with pytest.raises(SystemExit):  # the dagger recipe's rounds: one line, no traceback
        lodo.main(["--work", str(tmp_path / "w2"), "--hold-out", "H", "--recipes", "dagger"])
    assert "resume with their --jungle-share (a new --work)" in capsys.readouterr().err


def test_a_stopped_experiment_trains_again_what_it_had_not_finished(tmp_path, monkeypatch, model_file):
    """The model file of a run stopped part way holds its best epoch so far (bidil-train) or its
    start (the NCP stage): the experiments go by the epochs its metrics file has finished."""
    import shutil

    import models.train
    import models.train_ncps
    from models.training_run import epochs_done, paths_for, write_metrics
    from recordings.experiments.closed_loop_lodo import train_recipe
    from recordings.stages import train_stage

    asked = []
    monkeypatch.setattr(models.train, "train", lambda cfg: asked.append(("train", cfg.resume, cfg.force)) or cfg.out)
    monkeypatch.setattr(models.train_ncps, "train_ncps",
                        lambda cfg, features: asked.append(("stage", cfg.force)) or cfg.out)
    out = tmp_path / "recovery.pt"
    assert epochs_done(out) == 0
    train_recipe("recovery", [SAMPLE], out, 0, 2, 100)               # nothing there: a fresh run
    shutil.copy(model_file, out)
    write_metrics(paths_for(out)["metrics"], [{"epoch": 1, "val_mse": 0.1}])
    train_recipe("recovery", [SAMPLE], out, 0, 2, 100)               # one epoch of two, no resume file: again
    paths_for(out)["resume"].write_bytes(b"")
    train_recipe("recovery", [SAMPLE], out, 0, 2, 100)               # with its resume file: goes on
    write_metrics(paths_for(out)["metrics"], [{"epoch": 1, "val_mse": 0.1}, {"epoch": 2, "val_mse": 0.1}])
    assert epochs_done(out) == 2
    assert train_recipe("recovery", [SAMPLE], out, 0, 2, 100) == out  # finished: kept
    stage = tmp_path / "stateful_r0.pt"
    shutil.copy(model_file, stage)                                   # the stage writes its start first
    train_stage(model_file, [SAMPLE], {}, stage, True, 0, 2, {})
    write_metrics(paths_for(stage)["metrics"], [{"epoch": 1, "val_mse": 0.1}, {"epoch": 2, "val_mse": 0.1}])
    train_stage(model_file, [SAMPLE], {}, stage, True, 0, 2, {})     # finished: kept
    assert asked == [("train", False, False), ("train", False, True), ("train", True, False), ("stage", True)]


def test_a_stage_and_its_fine_tune_keep_the_architecture_and_smoothing_of_the_model_they_start_from(tmp_path):
    """train_stage and end_to_end train the model file they are given as it was made: its
    architecture and the seconds its labels were smoothed over (its provenance), not the
    default's; end_to_end augments and adds camera noise as asked."""
    import torch

    from models.checkpoint import read_record, save_model
    from models.nets import DriveNet
    from recordings.stages import end_to_end, train_stage

    torch.manual_seed(0)
    init = save_model(tmp_path / "ncp.pt", DriveNet("cnn_ncp").eval(), provenance={"smooth_s": 0.5})
    stage = train_stage(init, [SAMPLE], {}, tmp_path / "stage.pt", True, 0, 1, {}, seq_len=4, carry=2)
    tuned = end_to_end(init, [SAMPLE], {}, tmp_path / "tuned.pt", False, 0, 16, epochs=1, augment_p=0.6,
                       camera_noise="gaussian:0.1")
    for out in (stage, tuned):
        rec = read_record(out)
        assert (rec["arch"], rec["provenance"]["smooth_s"]) == ("cnn_ncp", 0.5)
    prov = read_record(tuned)["provenance"]
    assert (prov["augment_p"], prov["camera_noise"]) == (0.6, "gaussian:0.1")


def test_the_lodo_stage_drives_the_rounds_it_is_given_each_over_the_last(tmp_path, monkeypatch, capsys):
    """--stage-rounds N: the stage, then N rounds, each driving the last round's model and
    fine-tuning it on every drive so far (the twin's and its own), for half the epochs."""
    from pathlib import Path

    import recordings.experiments.closed_loop_lodo as lodo
    import recordings.stages as scl

    trained = []
    monkeypatch.setattr(scl, "drives", lambda model, srcs, out, frames, seed, progress=False: {out: Path(model.name)})
    monkeypatch.setattr(scl, "train_stage", lambda init, logs, on_policy, out, stateful, seed, epochs, features,
                        **stage: trained.append((init.name, sorted(p.name for p in on_policy), out.name,
                                                 epochs, stage.get("keep_init"))) or out)
    monkeypatch.setattr(lodo, "training_recordings", lambda: {"H": (SAMPLE, "jungle"), "L": (SAMPLE, "lake")})
    monkeypatch.setattr(lodo, "evaluate", lambda model, log, track, frames: {"autonomy_pct": 90.0, "skill_pct": 40.0,
                                                                              "file": str(model)})
    work = tmp_path / "w"
    (work / "H" / "seed0" / "dagger").mkdir(parents=True)
    (work / "H" / "seed0" / "dagger" / "model.pt").write_bytes(b"")
    (work / "H" / "seed0" / "dagger" / "rounds.json").write_text(json.dumps(
        {"rounds": [{"drives": [{"dir": "twin_drive", "source": str(SAMPLE), "written": True}]}]}))
    lodo.main(["--work", str(work), "--hold-out", "H", "--recipes", "stateful", "--stage-rounds", "3"])
    twin, own = ["twin_drive"], [f"drives-stateful_r{r}" for r in (1, 2, 3)]
    assert trained == [("model.pt", twin, "stateful_r0.pt", 20, None),
                       ("stateful_r0.pt", own[:1] + twin, "stateful_r1.pt", 10, True),
                       ("stateful_r1.pt", own[:2] + twin, "stateful_r2.pt", 10, True),
                       ("stateful_r2.pt", own + twin, "stateful_r3.pt", 10, True)]
    kept = json.loads((work / "results.json").read_text())["H|stateful|0"]
    assert kept["stage_rounds"] == 3 and kept["options"]["stage_rounds"] == 3 and kept["file"].endswith("r3.pt")
    with pytest.raises(SystemExit):  # a result made with 3 rounds is not another's
        lodo.main(["--work", str(work), "--hold-out", "H", "--recipes", "stateful"])
    assert "made with --stage-rounds 3" in capsys.readouterr().err
    trained.clear()  # --stage-round-keep own: each round keeps its own best epoch, better than its init or not
    (tmp_path / "own" / "H").mkdir(parents=True)
    (tmp_path / "own" / "H" / "seed0").symlink_to(work / "H" / "seed0")  # the same twin
    lodo.main(["--work", str(tmp_path / "own"), "--hold-out", "H", "--recipes", "stateful",
               "--stage-round-keep", "own"])
    assert [t[-1] for t in trained] == [None, False]
    tuned = []  # the end-to-end recipes: over the stage's last round, on every drive its rounds trained on
    monkeypatch.setattr(scl, "end_to_end", lambda init, logs, on_policy, out, stateful, seed, frames, **kw:
                        tuned.append((init.name, sorted(p.name for p in on_policy), out.name, stateful, frames)) or out)
    lodo.main(["--work", str(work), "--hold-out", "H", "--recipes", "stateful_e2e", "control_e2e",
               "--stage-rounds", "3", "--max-items", "15000"])
    assert tuned[0] == ("stateful_r3.pt", own + twin, "stateful_e2e.pt", True, 15000)
    assert tuned[1] == ("control_r3.pt", [f"drives-control_r{r}" for r in (1, 2, 3)] + twin, "control_e2e.pt", False,
                        15000)


def test_the_end_to_end_fine_tune_trains_the_whole_network_with_the_state_or_without(tmp_path, model_file):
    """stateful_closed_loop.end_to_end: runs of seq_len x carry frames with the state carried in
    seconds (or, the control, frames from zero), the same frames an epoch, trunk and NCPs both
    moved; a finished run is kept, not trained again."""
    from pathlib import Path

    import torch

    from models.checkpoint import load_model
    from models.training_run import paths_for
    from recordings.stages import end_to_end

    drive = collect(model_file, [Source(SAMPLE)], tmp_path / "round", 20, seed=0, speed_modes=("server",),
                    progress=False)[0]["dir"]
    before, _ = load_model(model_file)
    for stateful, mode, unit, items in ((True, "sequence", "second", 2), (False, "frame", "frame", 16)):
        out = end_to_end(model_file, [SAMPLE], {Path(drive): SAMPLE}, tmp_path / f"{mode}.pt", stateful, 0, 16,
                         epochs=1, seq_len=4, carry=2)
        net, rec = load_model(out)
        prov = rec["provenance"]
        assert (rec["time_unit"], prov["mode"], prov["max_items"], prov["lr"]) == (unit, mode, items, 1e-4)
        assert (prov["carry"], prov["augment_p"], prov["on_policy"]) == (2 if stateful else 1, 0.0, [drive])
        assert prov["batch"] == (8 if stateful else 32)  # the control's batch: a stateful batch's frames
        moved = [k for k, v in before.state_dict().items() if not torch.equal(v, net.state_dict()[k])]
        assert any(k.startswith("trunk.") for k in moved) and any(k.startswith("ncps.") and "cm" not in k
                                                                   for k in moved)
        stamp = out.stat().st_mtime_ns
        assert end_to_end(model_file, [SAMPLE], {Path(drive): SAMPLE}, out, stateful, 0, 16, epochs=1,
                          seq_len=4, carry=2) == out and out.stat().st_mtime_ns == stamp
        assert paths_for(out)["metrics"].exists()
