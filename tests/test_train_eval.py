"""bidil-train and bidil-eval end to end: the sample recording, synthetic comma.ai, the shared lake logs."""

import csv
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from models.checkpoint import load_model
from models.evaluate import ZERO, evaluate, table_rows
from models.train import main as train_main  # bidil-train, in process, for its refusals
from recordings.logs.comma import write_comma
from recordings.worlds.synthetic.render import render
from recordings.worlds.synthetic.track import TRACKS
from tests.conftest import ROOT, SAMPLE, UDACITY, need, run_cli, run_main



@pytest.mark.slow
def test_train_frame_mode_then_resume(tmp_path):
    out = tmp_path / "m.pt"
    r = run_cli("bidil-train", str(SAMPLE), "--arch", "cnn_ncp", "--out", str(out), "--epochs", "2", timeout=300)
    assert r.returncode == 0, r.stderr
    assert "best val MSE" in r.stdout and "frame/s" in r.stderr  # the progress bar
    net, rec = load_model(out)
    assert rec["arch"] == "cnn_ncp" and rec["time_unit"] == "frame" and rec["provenance"]["mode"] == "frame"
    with open(tmp_path / "m.metrics.csv") as f:
        rows = list(csv.DictReader(f))
    assert [int(r["epoch"]) for r in rows] == [1, 2]
    assert all(float(r["train_mse"]) > 0 and float(r["val_mse"]) > 0 for r in rows)
    assert (tmp_path / "m.loss.png").stat().st_size > 1000
    best = min(float(r["val_mse"]) for r in rows)
    assert rec["metrics"]["val_mse"] == pytest.approx(best)
    r = run_cli("bidil-train", str(SAMPLE), "--arch", "cnn_ncp", "--out", str(out), "--epochs", "2")
    assert r.returncode == 2 and "exists" in r.stderr
    r = run_cli("bidil-train", str(SAMPLE), "--arch", "cnn_ncp", "--out", str(out), "--epochs", "3", "--resume",
                timeout=300)
    assert r.returncode == 0, r.stderr
    with open(tmp_path / "m.metrics.csv") as f:
        assert [int(r["epoch"]) for r in csv.DictReader(f)] == [1, 2, 3]


@pytest.mark.slow
def test_train_sequence_mode_learns(tmp_path):
    from models.train import train
    from models.training_run import TrainConfig

    out = train(TrainConfig(logs=[str(SAMPLE)], arch="cnn_dncp_v2", out=str(tmp_path / "s.pt"), mode="sequence",
                            seq_len=8, epochs=3, batch=8, lr=1e-3, augment_p=0.0, progress=False))
    net, rec = load_model(out)
    assert rec["time_unit"] == "second" and rec["provenance"]["seq_len"] == 8
    assert rec["nominal_dt_s"] == pytest.approx(1 / 15, abs=0.002)
    with open(tmp_path / "s.metrics.csv") as f:
        train_mse = [float(r["train_mse"]) for r in csv.DictReader(f)]
    assert train_mse[-1] < train_mse[0]  # it learns something on data it sees


def test_train_on_synthetic_comma_files(tmp_path):
    rng = np.random.default_rng(0)
    n = 60
    track = TRACKS["lake"]
    curv = track.curvature()[: n * 4 : 4]
    frames = np.stack([render(track, *track.centre[4 * i], float(track.heading(4 * i)), rng=rng).transpose(2, 0, 1)
                       for i in range(n)])
    for name in ("sunny_a", "sunny_b"):
        write_comma(tmp_path / "comma", name, frames, curv * 3000, np.full(n, 12.0))
    listing = tmp_path / "sunny.txt"
    listing.write_text("\n".join(str(p) for p in sorted((tmp_path / "comma" / "camera").glob("*.h5"))) + "\n")
    out = tmp_path / "c.pt"
    r = run_cli("bidil-train", f"@{listing}", "--arch", "cnn_dncp_v4", "--out", str(out), "--epochs", "1",
                "--mode", "sequence", "--seq-len", "4", timeout=300)
    assert r.returncode == 0, r.stderr
    net, rec = load_model(out)
    assert rec["preprocess"]["name"] == "comma_rgb" and tuple(rec["input_hw"]) == (80, 120)
    assert rec["steering"]["degrees_at_1"] == 100.0 and rec["steering"]["source"] == "comma.ai"
    r = run_cli("bidil-eval", str(out), "--log", str(tmp_path / "comma" / "camera" / "sunny_a.h5"))
    assert r.returncode == 0, r.stderr
    assert "sunny_a" in r.stdout and ZERO in r.stdout


def test_eval_feeds_each_model_its_own_crop(tmp_path):
    import torch

    from models.checkpoint import save_model
    from models.nets import DriveNet
    from models.preprocess import udacity_yuv

    torch.manual_seed(0)
    net = DriveNet("cnn").eval()
    paper = save_model(tmp_path / "paper.pt", net)
    tall = save_model(tmp_path / "tall.pt", net, preprocess=udacity_yuv(40))  # the same weights, a taller crop
    both = {r.model: r.predictions for r in evaluate([paper, tall], [SAMPLE]) if r.model != ZERO}
    alone = next(r.predictions for r in evaluate([tall], [SAMPLE]) if r.model != ZERO)
    assert np.array_equal(both["tall"], alone)  # fed the rows 40:-25 with the other model beside it
    assert np.abs(both["tall"] - both["paper"]).max() > 1e-4  # and not the paper's rows 60:-25


def test_a_run_from_an_init_crops_as_the_init_did_and_refuses_another_crop_top_or_clahe(tmp_path):
    from models.checkpoint import save_model
    from models.nets import DriveNet
    from models.preprocess import UDACITY_YUV, udacity_yuv
    from models.training_run import udacity_spec

    tall = str(save_model(tmp_path / "tall.pt", DriveNet("cnn").eval(), preprocess=udacity_yuv(40)))
    assert udacity_spec() is UDACITY_YUV and udacity_spec(30)["rows"] == [30, -25]
    assert udacity_spec(init=tall) == udacity_spec(40, tall) == udacity_yuv(40)  # a DAgger round, a stage
    with pytest.raises(ValueError, match="crop-top 30"):
        udacity_spec(30, tall)
    equalised = str(save_model(tmp_path / "clahe.pt", DriveNet("cnn").eval(), preprocess=udacity_yuv(clahe=True)))
    assert udacity_spec(init=equalised) == udacity_spec(clahe=True, init=equalised) == udacity_yuv(clahe=True)
    with pytest.raises(ValueError, match="clahe"):
        udacity_spec(clahe=True, init=tall)  # an init trained without it
    with pytest.raises(ValueError, match="another limit"):
        udacity_spec(clahe=2.0, init=equalised)  # an init equalised at the limit of 3


@pytest.mark.slow
def test_eval_table_and_report(tmp_path):
    from models.checkpoint import save_model
    from models.nets import DriveNet

    a = save_model(tmp_path / "a.pt", DriveNet("cnn").eval())
    b = save_model(tmp_path / "b.pt", DriveNet("cnn_dncp").eval())
    results = evaluate([a, b], [SAMPLE])
    rows = table_rows(results)
    assert [r["model"] for r in rows] == [ZERO, "a", "b"]
    zero = rows[0]
    assert zero["skill"] == 0.0 and zero["frames"] == 150
    assert rows[1]["vs_first_pct"] == 0.0
    for r in rows[1:]:
        assert r["skill"] == pytest.approx(1 - r["mse"] / zero["mse"])
    val = table_rows(evaluate([a], [SAMPLE], part="val"))
    assert val[0]["frames"] == 30
    report = tmp_path / "rep"
    r = run_cli("bidil-eval", str(a), str(b), "--log", str(SAMPLE), "--state", "reset", "--report", str(report))
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith("| model | log |") and r.stdout.count("\n| ") == 3
    assert (report / "eval.csv").exists() and (report / "sample.png").stat().st_size > 1000
    r = run_cli("bidil-eval", str(a), "--log", str(SAMPLE), "--report", str(report))
    assert r.returncode == 2 and "not empty" in r.stderr


def test_torchrun_two_cpu_processes(tmp_path):
    torchrun = Path(sys.executable).parent / "torchrun"
    out = tmp_path / "ddp.pt"
    env = dict(os.environ, OMP_NUM_THREADS="1")
    r = subprocess.run([str(torchrun), "--standalone", "--nproc_per_node", "2", "-m", "models.train",
                        str(SAMPLE), "--arch", "cnn_dncp", "--out", str(out), "--epochs", "1", "--device", "cpu"],
                       capture_output=True, text=True, timeout=300, env=env, cwd=ROOT)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "2 process(es)" in r.stderr and "ddp: 2 ranks, parameters in sync" in r.stderr
    net, rec = load_model(out)
    assert rec["provenance"]["world_size"] == 2


def test_carry_passes_the_state_from_window_to_window(tmp_path, monkeypatch, capsys):
    """--carry 3: each item is 3 windows back to back; the 2nd and 3rd start from the state the one
    before left (detached), with an optimiser step per window."""
    from models import train as tr

    calls = []

    class Spy(tr.DriveNet):
        def forward(self, frames, state=None, dt=1.0):
            if self.training:
                calls.append((frames.shape[1], state is None or state[0].requires_grad))
            return super().forward(frames, state, dt)

    monkeypatch.setattr(tr, "DriveNet", Spy)
    out = tr.train(tr.TrainConfig(logs=[str(SAMPLE)], arch="cnn_ncp", out=str(tmp_path / "c.pt"), mode="sequence",
                                  seq_len=4, carry=3, stride=12, epochs=1, batch=4, augment_p=0.0, progress=False))
    assert len(calls) >= 9 and len(calls) % 3 == 0 and all(t == 4 for t, _ in calls)
    # True: started from zero (or from a state still attached to the last graph, which would be a bug)
    assert [fresh for _, fresh in calls] == [True, False, False] * (len(calls) // 3)
    _, rec = load_model(out)
    assert rec["provenance"]["carry"] == 3 and rec["time_unit"] == "second"
    code, err = run_main(train_main, [str(SAMPLE), "--arch", "cnn_ncp", "--out", str(tmp_path / "f.pt"), "--carry", "2"],
                         capsys)
    assert code == 2 and "--carry needs --mode sequence" in err


@pytest.mark.slow
def test_train_and_eval_on_the_shared_lake_logs(tmp_path):
    """The real data (skipped without ../shared): 2 frame-mode epochs of cnn_dncp_v2 on both lake
    logs, then the held-out parts replayed; the model must beat always predicting 0 (2026-12-18 at 1e4ccec,
    2 epochs: 0.83 of its MSE)."""
    logs = [str(need(UDACITY / name)) for name in ("lake_curves", "lake_recover")]
    out = tmp_path / "lake.pt"
    r = run_cli("bidil-train", *logs, "--arch", "cnn_dncp_v2", "--out", str(out), "--epochs", "2", timeout=600)
    assert r.returncode == 0, r.stderr
    r = run_cli("bidil-eval", str(out), "--log", *logs, "--part", "val", "--report", str(tmp_path / "rep"),
                timeout=300)
    assert r.returncode == 0, r.stderr
    assert "lake_curves" in r.stdout and "lake_recover" in r.stdout and ZERO in r.stdout
    assert list((tmp_path / "rep").glob("*.csv")) and list((tmp_path / "rep").glob("*.png"))
    results = evaluate([out], [Path(p) for p in logs], part="val")
    mse = {(x.model, x.log): x.mse for x in results}
    model_mean = np.mean([mse[("lake", log)] for log in ("lake_curves", "lake_recover")])
    zero_mean = np.mean([mse[(ZERO, log)] for log in ("lake_curves", "lake_recover")])
    assert model_mean < 0.9 * zero_mean, (model_mean, zero_mean)


def test_a_run_that_learned_nothing_is_called_collapsed(tmp_path):
    from models.checkpoint import save_model
    from models.dataset import load_recordings, split
    from models.nets import DriveNet
    from models.train import train
    from models.training_run import TrainConfig, collapsed

    out = train(TrainConfig(logs=[str(SAMPLE)], arch="cnn", out=str(tmp_path / "c.pt"), epochs=1, progress=False))
    m = load_model(out)[1]["metrics"]
    (rec,) = load_recordings([SAMPLE])
    val = np.concatenate([rec.steering[s.lo:s.hi] for s in split([rec], 0.2)[1]]).astype(np.float64)
    assert m["val_mse_zero"] == pytest.approx(float(np.mean(val ** 2)))
    assert collapsed(out) == (m["val_mse"] >= 0.95 * m["val_mse_zero"])
    net = DriveNet("cnn")
    dead = save_model(tmp_path / "dead.pt", net, metrics={"val_mse": 0.0290, "val_mse_zero": 0.0295, "epoch": 1})
    alive = save_model(tmp_path / "alive.pt", net, metrics={"val_mse": 0.0200, "val_mse_zero": 0.0295, "epoch": 1})
    assert collapsed(dead) and not collapsed(alive)


def test_precision_auto_takes_bf16_only_where_it_is_native(capsys, monkeypatch):
    from models import training_run

    for native in (True, False):
        monkeypatch.setattr(training_run, "native_bf16", lambda device_type, native=native: native)
        assert training_run.resolve_precision("auto", "cpu") == ("bf16" if native else "fp32")
        assert training_run.resolve_precision("fp32", "cpu") == "fp32"
        assert training_run.resolve_precision("bf16", "cpu") == "bf16"  # asked for: kept
        warned = "emulated" in capsys.readouterr().err
        assert warned == (not native)
    with pytest.raises(ValueError, match="precision"):
        training_run.resolve_precision("fp16", "cpu")


def test_balance_weights_lift_the_rare_large_steering():
    from models.dataset import balance_weights

    labels = np.r_[np.zeros(900), np.full(90, 0.5), np.full(10, -0.95)]
    uniform, half, flat = (balance_weights(labels, p) for p in (0.0, 0.5, 1.0))
    assert np.allclose(uniform, 1 / 1000)
    share = lambda w: (w[:900].sum(), w[900:990].sum(), w[990:].sum())  # noqa: E731
    assert np.allclose(share(flat), 1 / 3)  # every |label| bin drawn equally often
    assert share(uniform)[2] < share(half)[2] < share(flat)[2] and all(abs(w.sum() - 1) < 1e-9 for w in (half, flat))


@pytest.mark.slow
def test_log_weight_draws_a_recording_more_often(tmp_path, monkeypatch, capsys):
    import shutil

    from models import train as train_module
    from models.training_run import TrainConfig
    from recordings.logs.public import track_share_weights

    other = tmp_path / "other"
    shutil.copytree(SAMPLE, other)
    weights = track_share_weights([(SAMPLE, "lake"), (other, "jungle")], "jungle", 0.75)
    assert weights == {str(other): pytest.approx(3.0)}  # the same rows: 3 to 1 gives it 75% of the draws
    drawn = []
    real_batches = train_module.batches

    def spy(ds, batch, order, workers):
        if np.asarray(order).size == 400:
            drawn.append((ds.weights()[order] == 3.0).mean())
        return real_batches(ds, batch, order, workers)

    monkeypatch.setattr(train_module, "batches", spy)
    out = train_module.train(TrainConfig(logs=[str(SAMPLE), str(other)], arch="cnn", out=str(tmp_path / "w.pt"),
                                         epochs=1, max_items=400, log_weights=weights, progress=False))
    assert 0.68 < drawn[0] < 0.82  # 75% of 400 draws, where uniform draws give 50%
    named_otherwise = {os.path.relpath(other): 3.0}  # the same log, named relative to the working directory
    train_module.train(TrainConfig(logs=[str(SAMPLE), str(other)], arch="cnn", out=str(tmp_path / "r.pt"),
                                   epochs=1, max_items=400, log_weights=named_otherwise, progress=False))
    assert 0.68 < drawn[1] < 0.82
    assert load_model(out)[1]["provenance"]["log_weights"] == weights
    for bad in (f"{tmp_path / 'nowhere'}=2", f"{other}=0", f"{other}=x"):
        code, err = run_main(train_main, [str(SAMPLE), str(other), "--arch", "cnn", "--out", str(tmp_path / "x.pt"),
                                          "--log-weight", bad], capsys)
        assert code == 2 and "--log-weight" in err and not (tmp_path / "x.pt").exists()


def test_train_with_balance_draws_the_large_steering_more_often(tmp_path, monkeypatch, capsys):
    from models import train as train_module
    from models.training_run import TrainConfig

    drawn = {}
    real_batches = train_module.batches

    def spy(ds, batch, order, workers):
        drawn.setdefault(train_module.np.asarray(order).size, []).append(np.abs(ds.labels()[order]).mean())
        return real_batches(ds, batch, order, workers)

    monkeypatch.setattr(train_module, "batches", spy)
    means = {}
    for power in (0.0, 1.0):
        drawn.clear()
        out = train_module.train(TrainConfig(logs=[str(SAMPLE)], arch="cnn", out=str(tmp_path / f"b{power:g}.pt"),
                                             epochs=1, max_items=100, balance=power, smooth_s=1.5, progress=False))
        (means[power],) = drawn[100]
        assert load_model(out)[1]["provenance"].get("balance", 0.0) == power
    assert means[1.0] > 1.25 * means[0.0]  # the sample's bends drawn more often than its straights
    code, err = run_main(train_main, [str(SAMPLE), "--arch", "cnn", "--out", str(tmp_path / "x.pt"), "--balance", "-1"],
                         capsys)
    assert code == 2 and "--balance" in err


def test_train_recovery_options_are_in_the_provenance_and_need_recovery(tmp_path, capsys):
    from models import train as train_module
    from models.training_run import TrainConfig

    out = train_module.train(TrainConfig(logs=[str(SAMPLE)], arch="cnn", out=str(tmp_path / "r.pt"), epochs=1,
                                         max_items=20, recovery=True, recovery_mph=9.0, recovery_heading_deg=20.0,
                                         progress=False))
    prov = load_model(out)[1]["provenance"]
    assert (prov["recovery_mph"], prov["recovery_heading_deg"]) == (9.0, 20.0)
    for bad, says in ((["--recovery-mph", "9"], "need --recovery"), (["--recovery", "--recovery-mph", "-1"], ">= 0"),
                      (["--recovery", "--recovery-heading-deg", "40"], "(0, 30]"),
                      (["--recovery-heading-deg", "20"], "need --recovery"),
                      (["--brightness-shift", "1.5"], "0 to 1"), (["--brightness-shift", "0.2", "--augment-p", "0"],
                                                                  "--augment-p > 0"),
                      (["--colour-gain", "1"], "below 1"), (["--colour-gain", "0.2", "--augment-p", "0"], "--augment-p > 0")):
        code, err = run_main(train_main, [str(SAMPLE), "--arch", "cnn", "--out", str(tmp_path / "x.pt"), *bad], capsys)
        assert code == 2 and says in err and not (tmp_path / "x.pt").exists()


def test_train_a_bins_head_keeps_it_through_the_stateful_stage(tmp_path, capsys):
    from models.train import train
    from models.training_run import TrainConfig
    from models.policy import DrivePolicy

    out = train(TrainConfig(logs=[str(SAMPLE)], arch="cnn_dncp_v2", out=str(tmp_path / "b.pt"), epochs=1,
                            max_items=40, bins=11, readout="mode", progress=False))
    net, rec = load_model(out)
    assert (rec["bins"], rec["readout"], net.bins, net.readout) == (11, "mode", 11, "mode")
    assert rec["provenance"]["bins"] == 11 and 0 < rec["metrics"]["val_mse"] < 1  # the readout's MSE
    frame = np.full((160, 320, 3), 120, np.uint8)
    assert -1 <= DrivePolicy(net, rec).step(frame) <= 1
    seq = train(TrainConfig(logs=[str(SAMPLE)], arch="cnn_dncp_v2", out=str(tmp_path / "s.pt"), mode="sequence",
                            seq_len=4, epochs=1, batch=4, init=str(out), freeze_trunk=True, recovery=True,
                            max_items=8, progress=False))
    assert load_model(seq)[1]["bins"] == 11
    for bad in (["--bins", "1"], ["--bins", "11", "--init", str(out)], ["--readout", "median"]):
        code, err = run_main(train_main, [str(SAMPLE), "--out", str(tmp_path / "x.pt"), *bad], capsys)
        assert code == 2 and not (tmp_path / "x.pt").exists()


def test_lodo_runs_sharing_a_work_folder_keep_each_others_results(tmp_path):
    import json

    from models.experiments.lodo import record

    path, budget = tmp_path / "results.json", {"epochs": 1}
    mine, theirs = {}, {}
    record(path, "f1", "cnn_s0", {"skill": 0.2}, budget, mine)
    record(path, "f1", "cnn_s1", {"skill": 0.3}, budget, theirs)  # another run, started before
    assert set(json.loads(path.read_text())["f1"]) == {"cnn_s0", "cnn_s1"}
    path.write_text(json.dumps({"_budget": budget}))  # a writer that dropped every row
    results = record(path, "f2", "cnn_s0", {"skill": 0.1}, budget, mine)
    assert results == json.loads(path.read_text())
    assert results["f1"] == {"cnn_s0": {"skill": 0.2, "budget": budget}} and set(results["f2"]) == {"cnn_s0"}
