"""The stateful stage: a frame model's trunk frozen, its NCPs retrained over runs with the state carried."""

from pathlib import Path

import numpy as np
import pytest
import torch

from models.checkpoint import load_model, read_record, save_model
from models.dataset import load_recordings, nominal_dt_s, segments
from models.nets import DriveNet
from models.train import main as train_main  # bidil-train, in process, for its refusals
from models.training_run import TrainConfig, initial_net
from models.train_ncps import FeatureRuns, feature_bank, features, train_ncps, trunk_dropout
from tests.conftest import SAMPLE, run_cli, run_main


@pytest.fixture(scope="module")
def frame_model(tmp_path_factory):
    torch.manual_seed(3)
    return save_model(tmp_path_factory.mktemp("init") / "frame.pt", DriveNet("cnn_dncp_v2").eval(), time_unit="frame",
                      nominal_dt_s=1 / 15, provenance={"source": "test"})


def test_a_frame_model_in_seconds_steps_as_it_did_at_the_nominal_rate(frame_model):
    """cm is scaled by the frame period: at dt = that period (seconds) every step, from the zero
    state and from a carried one, is the frame model's step at dt 1 frame."""
    frame_net, rec = load_model(frame_model)
    seconds = initial_net(str(frame_model), "cnn_dncp_v2", rec["preprocess"], "second", 0.07).eval()
    x = torch.rand(2, 5, 66, 200, 3) * 255
    with torch.no_grad():
        y_frame, s_frame = frame_net(x, None, 1.0)
        y_sec, s_sec = seconds(x, None, 0.07)
        y2_frame, _ = frame_net(x, s_frame, 1.0)
        y2_sec, _ = seconds(x, s_sec, 0.07)
        y_slow, _ = seconds(x, None, 0.14)
    torch.testing.assert_close(y_sec, y_frame, rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(y2_sec, y2_frame, rtol=1e-5, atol=1e-6)
    assert not torch.allclose(y_slow, y_sec, atol=1e-4)  # and elapsed time matters
    with pytest.raises(ValueError, match="not cnn"):
        initial_net(str(frame_model), "cnn", rec["preprocess"], "second", 0.07)


def test_runs_label_cameras_and_mirrors_and_take_every_2nd_frame():
    (rec,) = load_recordings([SAMPLE], ("center", "left", "right"))
    n, codes = len(rec), {"center": 0, "left": 1, "right": 2}
    # features that say which row, camera and mirroring they came from
    bank = {(c, m): np.stack([np.arange(n), np.full(n, codes[c]), np.full(n, float(m))], 1).astype(np.float32)
            for c in codes for m in (False, True)}
    runs = FeatureRuns([(s, bank) for s in segments(rec, 0, n)], 20, 1 / 15, seed=1)
    x, y, dt = runs.draw(400)
    assert x.shape == (400, 20, 3) and y.shape == dt.shape == (400, 20)
    rows, camera, mirrored = x[..., 0].long(), x[:, 0, 1].long(), x[:, 0, 2].bool()
    assert (x[:, :, 1:] == x[:, :1, 1:]).all()  # one camera and one mirroring per run
    gaps = rows[:, 1:] - rows[:, :-1]
    assert (gaps == gaps[:, :1]).all() and set(gaps[:, 0].tolist()) == {1, 2}
    every2 = gaps[:, 0] == 2
    assert 0.1 < every2.float().mean() < 0.45  # RATE_P of the runs
    assert 0.45 < (camera == 0).float().mean() < 0.75 and 0.15 < mirrored.float().mean() < 0.45
    offset = torch.tensor([0.0, 0.2, -0.2])[camera][:, None]
    expected = (torch.from_numpy(rec.steering)[rows] + offset) * torch.where(mirrored, -1.0, 1.0)[:, None]
    torch.testing.assert_close(y, expected.clamp(-1, 1))
    t = torch.from_numpy(rec.t)
    torch.testing.assert_close(dt[:, 1:], (t[rows[:, 1:]] - t[rows[:, :-1]]).float().clamp(0.01, 0.5))
    assert float(dt[every2, 1:].mean()) == pytest.approx(2 * float(dt[~every2, 1:].mean()), rel=0.05)
    assert torch.all(dt[:, 0] == torch.tensor(1 / 15, dtype=torch.float32))


def test_a_wider_dt_range_takes_every_kth_frame_up_to_max_step():
    """max_step K: the runs at a lower rate skip 1 to K - 1 frames (each k about as often), the
    others none; the default (2) draws as before, every 2nd frame."""
    (rec,) = load_recordings([SAMPLE], ("center",))
    n = len(rec)
    bank = {("center", m): np.arange(n, dtype=np.float32)[:, None] for m in (False, True)}
    x, _, dt = FeatureRuns([(s, bank) for s in segments(rec, 0, n)], 20, 1 / 15, seed=1, max_step=4).draw(800)
    gaps = x[:, 1:, 0] - x[:, :-1, 0]
    assert (gaps == gaps[:, :1]).all()
    step = gaps[:, 0].long()
    assert set(step.tolist()) == {1, 2, 3, 4}
    assert 0.1 < (step > 1).float().mean() < 0.45  # RATE_P of the runs, spread over k = 2, 3, 4
    assert all(0.03 < (step == k).float().mean() < 0.15 for k in (2, 3, 4))
    assert float(dt[step == 4, 1:].mean()) == pytest.approx(4 * float(dt[step == 1, 1:].mean()), rel=0.05)


def test_ncp_scale_trains_fresh_wider_ncps_over_the_frozen_trunk(tmp_path, frame_model):
    """--ncp-scale 2: twice the inter and command neurons, fresh, under the init's trunk and
    features layer; the model file serves (its wirings stored); a later round from it keeps its NCPs."""
    from models.nets import default_wirings, scaled_wirings
    from models.train import train

    out = tmp_path / "wide.pt"
    cfg = dict(mode="sequence", seq_len=8, carry=2, epochs=1, max_items=8, batch=4, init=str(frame_model),
               freeze_trunk=True, ncp_scale=2.0, progress=False)
    features: dict = {}
    train_ncps(TrainConfig([str(SAMPLE)], "cnn_dncp_v2", str(out), lr=3e-3, **cfg), features)
    before, _ = load_model(frame_model)
    wide, rec = load_model(out)
    narrow, wider = default_wirings("cnn_dncp_v2"), scaled_wirings("cnn_dncp_v2", 2.0)
    assert [w.units for w in wide.wirings] == [w.units for w in wider] == [33, 41]  # (9+7)*2+1, (12+8)*2+1
    assert [w.units for w in narrow] == [17, 21]
    assert rec["provenance"]["ncp_scale"] == 2.0 and rec["time_unit"] == "second"
    for (name, p0), p1 in zip(before.trunk.state_dict().items(), wide.trunk.state_dict().values()):
        assert torch.equal(p0, p1), name
    assert torch.equal(before.features.weight, wide.features.weight)
    y, state = wide.step(torch.rand(1, 66, 200, 3) * 255, None, 1 / 15)
    assert y.shape == (1,) and [s.shape[1] for s in state] == [33, 41]
    round1 = tmp_path / "round1.pt"  # lr 0: the NCPs it starts from are what it saves
    train_ncps(TrainConfig([str(SAMPLE)], "cnn_dncp_v2", str(round1), lr=0.0, **{**cfg, "init": str(out)}), features)
    assert torch.equal(load_model(round1)[0].ncps[1].w, wide.ncps[1].w)
    with pytest.raises(ValueError, match="go with --freeze-trunk"):
        train(TrainConfig([str(SAMPLE)], "cnn_dncp_v2", str(tmp_path / "x.pt"), ncp_scale=2.0))
    with pytest.raises(ValueError, match="--max-frame-step must be at least 2"):
        train_ncps(TrainConfig([str(SAMPLE)], "cnn_dncp_v2", str(tmp_path / "x.pt"), **{**cfg, "max_frame_step": 1}))


def test_a_stage_keeps_its_init_unless_told_to_keep_its_own_best_epoch(tmp_path, frame_model):
    """At lr 0 no epoch beats the init on validation: by default the init stays (epoch 0, as a
    round whose drives do not help open loop); keep_init False saves the round's best epoch."""
    cfg = dict(mode="sequence", seq_len=8, carry=2, epochs=2, max_items=8, batch=4, init=str(frame_model),
               freeze_trunk=True, lr=0.0, progress=False)
    features: dict = {}
    for keep_init, epoch in ((True, 0), (False, 1)):
        out = tmp_path / f"keep-{keep_init}.pt"
        train_ncps(TrainConfig([str(SAMPLE)], "cnn_dncp_v2", str(out), keep_init=keep_init, **cfg), features)
        rec = read_record(out)
        assert rec["metrics"]["epoch"] == epoch
        assert rec["provenance"].get("keep_init", True) is keep_init


def test_train_ncps_keeps_the_trunk_and_learns_a_stateful_model(tmp_path, frame_model):
    out = tmp_path / "stateful.pt"
    features: dict = {}
    train_ncps(TrainConfig([str(SAMPLE)], "cnn_dncp_v2", str(out), mode="sequence", seq_len=8, carry=3, epochs=3,
                           batch=4, lr=3e-3, init=str(frame_model), freeze_trunk=True, progress=False), features)
    before, _ = load_model(frame_model)
    after, rec = load_model(out)
    assert rec["time_unit"] == "second" and rec["provenance"]["init"]["file"] == str(frame_model)
    assert rec["provenance"]["carry"] == 3 and rec["provenance"]["source"] == "bidil-train --freeze-trunk"
    for (name, p0), p1 in zip(before.trunk.state_dict().items(), after.trunk.state_dict().values()):
        assert torch.equal(p0, p1), name  # the trunk is frozen
    assert torch.equal(before.features.weight, after.features.weight)
    if rec["metrics"]["epoch"] > 0:  # an epoch beat the converted frame model: its NCPs moved
        assert not torch.equal(before.ncps[0].w, after.ncps[0].w)
    rows = (tmp_path / "stateful.metrics.csv").read_text().splitlines()
    assert len(rows) == 4 and rows[0].startswith("epoch,train_mse,val_mse")
    assert len(features) == 1  # the features were computed once and handed back for the control
    (key, bank), = features.items()
    assert set(bank) == {(c, m) for c in ("center", "left", "right") for m in (False, True)}
    # the control: the same training, every frame from the zero state, in frames
    control = tmp_path / "control.pt"
    train_ncps(TrainConfig([str(SAMPLE)], "cnn_dncp_v2", str(control), mode="frame", seq_len=8, carry=3, epochs=1,
                           batch=4, lr=3e-3, init=str(frame_model), freeze_trunk=True, progress=False), features)
    assert load_model(control)[1]["time_unit"] == "frame"
    # a later round starts from the stage's own output: the same frozen trunk, the same banks
    train_ncps(TrainConfig([str(SAMPLE)], "cnn_dncp_v2", str(tmp_path / "round1.pt"), mode="sequence", seq_len=8,
                           carry=3, epochs=1, max_items=8, batch=4, lr=3e-3, init=str(out), freeze_trunk=True,
                           progress=False), features)
    assert list(features) == [key]


def test_the_bank_holds_what_the_trunk_computes_for_each_view(frame_model):
    net, _ = load_model(frame_model)
    (rec,) = load_recordings([SAMPLE], ("center",))
    bank = feature_bank(net, rec, batch=64)
    from models.preprocess import preprocess

    frame = rec.cameras["center"][int(rec.frame_index[7])]
    with torch.no_grad():
        for mirrored, image in ((False, frame), (True, frame[:, ::-1].copy())):
            expected = net.encode(torch.from_numpy(preprocess(image, rec.spec, np.uint8))[None])[0].numpy()
            got = features(net, torch.from_numpy(bank[("center", mirrored)][7:8]))[0].numpy()
            if not mirrored:  # the same up to float16 storage
                np.testing.assert_allclose(got, expected, rtol=0.02, atol=0.02)
            else:  # mirroring the preprocessed image instead of the camera frame: the same up to resampling
                assert np.corrcoef(got, expected)[0, 1] > 0.98
        h = torch.from_numpy(bank[("center", False)][:32])
        assert trunk_dropout(net) == 0.5
        torch.manual_seed(0)
        dropped = features(net, h, 0.5)
        assert not torch.allclose(dropped, features(net, h)) and dropped.shape == (32, 100)


def test_freeze_trunk_needs_init(tmp_path, capsys):
    code, err = run_main(train_main, [str(SAMPLE), "--arch", "cnn_dncp_v2", "--out", str(tmp_path / "x.pt"),
                                      "--mode", "sequence", "--freeze-trunk"], capsys)
    assert code == 2 and err.strip().splitlines()[-1].startswith("error: --freeze-trunk needs --init")


def test_in_seconds_the_ltc_is_a_continuous_time_model(frame_model):
    """The same 0.14 s of the same view, sent as 2, 4 or 8 frames: the output converges as the
    frames come faster (first order, as the semi-implicit Euler solver should), so what counts is
    the elapsed time, not the number of frames."""
    _, rec = load_model(frame_model)
    net = initial_net(str(frame_model), "cnn_dncp_v2", rec["preprocess"], "second", 0.07).eval()
    f = torch.rand(1, 1, 100, generator=torch.Generator().manual_seed(0))
    with torch.no_grad():
        y = [float(net.decide(f.expand(1, n, 100), None, 0.14 / n)[0][0, -1]) for n in (2, 4, 8, 16)]
    steps = [abs(b - a) for a, b in zip(y, y[1:])]
    assert steps[0] > 1.5 * steps[1] > 2.25 * steps[2] and steps[2] < 0.01, y


def test_runs_from_the_centre_camera_only_without_side_cameras():
    (rec,) = load_recordings([SAMPLE], ("center", "left", "right"))
    n, codes = len(rec), {"center": 0, "left": 1, "right": 2}
    bank = {(c, m): np.full((n, 1), codes[c], np.float32) for c in codes for m in (False, True)}
    x, _, _ = FeatureRuns([(s, bank) for s in segments(rec, 0, n)], 20, 1 / 15, seed=1, side_cameras=False).draw(200)
    assert (x == 0).all()
    centre_only = {k: v for k, v in bank.items() if k[0] == "center"}  # a drive's log: the centre camera only
    x, _, _ = FeatureRuns([(s, centre_only) for s in segments(rec, 0, n)], 20, 1 / 15, seed=1).draw(50)
    assert (x == 0).all()


def test_runs_come_from_a_weighted_recording_as_often_as_its_weight_says():
    (rec,) = load_recordings([SAMPLE], ("center",))
    heavy = load_recordings([SAMPLE], ("center",), weights={str(SAMPLE): 3.0})[0]
    assert (rec.weight, heavy.weight) == (1.0, 3.0)
    bank = {("center", m): np.zeros((len(rec), 1), np.float32) for m in (False, True)}
    bank_heavy = {k: v + 1 for k, v in bank.items()}  # features that say which recording a run came from
    runs = FeatureRuns([(s, bank) for s in segments(rec, 0, len(rec))]
                       + [(s, bank_heavy) for s in segments(heavy, 0, len(heavy))], 8, 1 / 15, seed=0,
                       side_cameras=False)
    x, _, _ = runs.draw(400)
    assert 0.68 < float(x[:, 0, 0].mean()) < 0.82  # 3 to 1: 75% of the runs


def test_the_ncps_train_on_drives_made_closed_loop(tmp_path, frame_model):
    """--on-policy with --freeze-trunk: a drive's frames (centre camera, its labels, its simulated
    time) join the runs in full; --recovery leaves the side cameras out."""
    from recordings.dagger import Source, collect

    runs = collect(frame_model, [Source(SAMPLE)], tmp_path / "round-1", 40, seed=0, speed_modes=("server",),
                   progress=False)
    drive = runs[0]["dir"]
    features: dict = {}
    out = tmp_path / "stateful.pt"
    train_ncps(TrainConfig([str(SAMPLE)], "cnn_dncp_v2", str(out), mode="sequence", seq_len=8, carry=2, epochs=1,
                           batch=4, lr=3e-3, init=str(frame_model), freeze_trunk=True, recovery=True,
                           on_policy=[drive], log_weights={drive: 2.0}, progress=False), features)
    prov = load_model(out)[1]["provenance"]
    assert prov["on_policy"] == [drive] and prov["camera_p"] == {"center": 1.0} and prov["recovery"]
    assert prov["log_weights"] == {drive: 2.0}
    banks = {Path(key[1]).name: bank for key, bank in features.items()}
    assert set(banks) == {SAMPLE.name, Path(drive).name}
    assert all(set(b) == {("center", False), ("center", True)} for b in banks.values())
    assert len(banks[Path(drive).name][("center", False)]) == runs[0]["written"]


def test_a_stage_and_its_rounds_label_their_drives_as_their_frame_twin(tmp_path):
    """The stage's own rounds (dagger.collect) label at the speed its twin's recovery views
    returned at (--recovery-mph) and smooth as its twin's labels were (--smooth-s), which the
    twin's provenance names and the stage's does not."""
    from recordings.dagger import labelling

    twin = save_model(tmp_path / "twin.pt", DriveNet("cnn_dncp_v2").eval(), time_unit="frame", nominal_dt_s=1 / 15,
                      provenance={"source": "test", "recovery": True, "recovery_mph": 9.0, "smooth_s": 0.75})
    features: dict = {}
    stage, again = tmp_path / "stage.pt", tmp_path / "round1.pt"
    for init, out in ((twin, stage), (stage, again)):
        train_ncps(TrainConfig([str(SAMPLE)], "cnn_dncp_v2", str(out), mode="sequence", seq_len=8, carry=2, epochs=1,
                               max_items=8, batch=4, lr=3e-3, init=str(init), freeze_trunk=True, progress=False),
                   features)
    assert "recovery_mph" not in load_model(stage)[1]["provenance"]
    assert labelling(twin) == labelling(stage) == labelling(again) == {"return_mph": 9.0, "smooth_s": 0.75}
    plain = save_model(tmp_path / "plain.pt", DriveNet("cnn_dncp_v2").eval(), time_unit="frame", nominal_dt_s=1 / 15,
                       provenance={"source": "test"})
    assert labelling(plain) == {"return_mph": None, "smooth_s": 1.5}  # each row's recorded speed; the recipe's 1.5 s


def coded_segments(rec, codes: dict) -> list:
    """The recording's segments, each view's features one number: its code in `codes` (view -> code)."""
    coded = {(c, m): np.full((len(rec), 1), codes[c], np.float32) for c in codes for m in (False, True)}
    return [(s, coded) for s in segments(rec, 0, len(rec))]


def frozen_trunk_cli(out: Path, frame_model, *extra: str) -> dict:
    """bidil-train's stateful stage over the frozen trunk, one short epoch with `extra`: the model's provenance."""
    r = run_cli("bidil-train", str(SAMPLE), "--arch", "cnn_dncp_v2", "--out", str(out), "--mode", "sequence",
                "--init", str(frame_model), "--freeze-trunk", "--recovery", "--seq-len", "8", "--epochs", "1",
                "--max-items", "8", *extra, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    return load_model(out)[1]["provenance"]


@pytest.mark.slow
def test_camera_noise_adds_the_perturbed_centre_view_and_a_share_of_runs_reads_it(tmp_path, frame_model, capsys):
    from models.perturb import parse_perturbation
    from models.train_ncps import NOISE_P, NOISY

    net, _ = load_model(frame_model)
    (rec,) = load_recordings([SAMPLE], ("center",))
    noise = parse_perturbation("gaussian:0.1")
    bank = feature_bank(net, rec, batch=64, noise=noise, seed=5)
    assert set(bank) == {("center", False), ("center", True), (NOISY, False), (NOISY, True)}
    assert not np.allclose(bank[(NOISY, False)], bank[("center", False)])
    np.testing.assert_array_equal(feature_bank(net, rec, batch=64, noise=noise, seed=5)[(NOISY, False)],
                                  bank[(NOISY, False)])  # seeded
    x, y, _ = FeatureRuns(coded_segments(rec, {"center": 0, NOISY: 1}), 20, 1 / 15, seed=1, side_cameras=False).draw(400)
    share = float((x[:, 0, 0] == 1).float().mean())
    assert abs(share - NOISE_P) < 0.07  # the noisy runs keep the centre camera's clean labels
    prov = frozen_trunk_cli(tmp_path / "noisy.pt", frame_model, "--camera-noise", "gaussian:0.1")
    assert prov["camera_noise"] == "gaussian:0.1" and prov["noise_p"] == NOISE_P
    for bad in (["--freeze-trunk", "--init", str(frame_model), "--mode", "sequence"], []):
        code, err = run_main(train_main, [str(SAMPLE), "--arch", "cnn_dncp_v2", "--out", str(tmp_path / "bad.pt"),
                                          "--camera-noise", "fog:1", *bad], capsys)
        assert code == 2 and "fog:1" in err


def test_the_frame_stages_light_adds_a_lit_centre_view_one_draw_a_block_and_a_share_of_runs_reads_it(
        tmp_path, frame_model, capsys):
    from models.augment import draw_light
    from models.preprocess import preprocess
    from models.train_ncps import LIGHT_BLOCK, LIT

    net, _ = load_model(frame_model)
    (rec,) = load_recordings([SAMPLE], ("center",))
    bank = feature_bank(net, rec, batch=64, seed=5, light=(0.2, 0.3))
    assert set(bank) == {("center", False), ("center", True), (LIT, False), (LIT, True)}
    assert not np.allclose(bank[(LIT, False)], bank[("center", False)])
    np.testing.assert_array_equal(feature_bank(net, rec, batch=64, seed=5, light=(0.2, 0.3))[(LIT, False)],
                                  bank[(LIT, False)])  # seeded
    rng = np.random.default_rng([5, 1])
    lights = [draw_light(rng, 0.2, 0.3) for _ in range(0, len(rec), LIGHT_BLOCK)]
    assert len(rec) > LIGHT_BLOCK + 10 and lights[0] != lights[1]
    for row in (3, LIGHT_BLOCK + 5):  # each row lit by its block's draw
        frame = lights[row // LIGHT_BLOCK].apply(np.asarray(rec.cameras["center"][int(rec.frame_index[row])]))
        with torch.no_grad():
            expected = net.trunk_output(torch.from_numpy(preprocess(frame, rec.spec, np.uint8))[None])[0].numpy()
        np.testing.assert_allclose(bank[(LIT, False)][row].astype(np.float32), expected, rtol=0.02, atol=0.02)
    segs = coded_segments(rec, {"center": 0, LIT: 2})
    x, _, _ = FeatureRuns(segs, 20, 1 / 15, seed=1, side_cameras=False, light_p=0.6).draw(400)
    assert abs(float((x[:, 0, 0] == 2).float().mean()) - 0.6) < 0.07
    x, _, _ = FeatureRuns(segs, 20, 1 / 15, seed=1, side_cameras=False).draw(100)
    assert not (x == 2).any()  # light_p 0: never read
    prov = frozen_trunk_cli(tmp_path / "lit.pt", frame_model, "--colour-gain", "0.3")
    assert (prov["colour_gain"], prov["brightness_shift"], prov["light_p"], prov["light_block"]) == (0.3, 0, 0.6,
                                                                                                     LIGHT_BLOCK)
    code, err = run_main(train_main, [str(SAMPLE), "--arch", "cnn_dncp_v2", "--out", str(tmp_path / "bad.pt"),
                                      "--freeze-trunk", "--init", str(frame_model), "--mode", "sequence",
                                      "--colour-gain", "0.3", "--augment-p", "0"], capsys)
    assert code == 2 and "--augment-p > 0" in err and not (tmp_path / "bad.pt").exists()


def test_min_tau_floors_every_neurons_leak_time_constant_from_the_first_step(tmp_path, frame_model):
    """--min-tau S: cm >= S * gleak in every LTC, in seconds for the stateful model and in frames
    (S / the nominal frame period) for its control; a neuron already slower is left alone."""
    from models.train import train

    cell = load_model(frame_model)[0].ncps[0]
    with torch.no_grad():
        cell.cm[:3] = torch.tensor([0.0, 0.01, 5.0])
        cell.gleak[:3] = torch.tensor([0.5, 0.5, 0.5])
    cm_before = cell.cm.detach().clone()
    cell.apply_weight_constraints(0.3)
    assert cell.cm[:3].tolist() == pytest.approx([0.15, 0.15, 5.0])
    slow = cm_before >= 0.3 * cell.gleak.detach()
    assert torch.equal(cell.cm.detach()[slow], cm_before[slow])
    features: dict = {}
    (rec,) = load_recordings([SAMPLE], ("center",))
    for mode, unit_s in (("sequence", 1.0), ("frame", nominal_dt_s([rec]))):
        out = tmp_path / f"{mode}.pt"
        train_ncps(TrainConfig([str(SAMPLE)], "cnn_dncp_v2", str(out), mode=mode, seq_len=8, carry=2, epochs=1,
                               max_items=8, batch=4, lr=3e-2, init=str(frame_model), freeze_trunk=True, min_tau=0.3,
                               progress=False), features)
        net, rec = load_model(out)
        assert rec["provenance"]["min_tau_s"] == 0.3
        for c in net.ncps:
            assert torch.all(c.cm >= 0.3 / unit_s * c.gleak - 1e-6)
    with pytest.raises(ValueError, match="--min-tau goes with --freeze-trunk"):
        train(TrainConfig([str(SAMPLE)], "cnn_dncp_v2", str(tmp_path / "x.pt"), min_tau=0.3))
    with pytest.raises(ValueError, match="--min-tau must be >= 0"):
        train(TrainConfig([str(SAMPLE)], "cnn_dncp_v2", str(tmp_path / "x.pt"), mode="sequence", init=str(frame_model),
                          freeze_trunk=True, min_tau=-1.0))


def test_distill_fits_the_stage_to_its_twins_steering_where_the_labels_leave_it_free(tmp_path, frame_model):
    """--distill W --teacher TWIN: W of the loss fits what TWIN steers on each frame from zero. At
    W = 1 the stage ends nearer the teacher's steering than the same training on the labels; a
    teacher with another CNN, a stateful one, or W without a teacher is refused."""
    from models.train_ncps import whole_segment_mse

    torch.manual_seed(7)
    twin = load_model(frame_model)[0]
    twin.ncps = DriveNet("cnn_dncp_v2").ncps  # the same CNN and features, other NCPs: it steers otherwise
    teacher = save_model(tmp_path / "teacher.pt", twin.eval(), time_unit="frame", nominal_dt_s=1 / 15,
                         provenance={"source": "test"})
    (rec,) = load_recordings([SAMPLE], ("center",))
    bank = feature_bank(twin, rec)
    with torch.no_grad():
        x = features(twin, torch.from_numpy(bank[("center", False)]))
        taught = twin.steering(twin.decide(x[:, None], None, 1.0)[0]).reshape(-1).numpy()
    rec.steering = taught.astype(rec.steering.dtype)  # scored against the teacher's steering, not the labels
    seg = [(s, bank) for s in segments(rec, 0, len(rec))]
    features_cache: dict = {}
    gap = {}
    for w in (0.0, 1.0):
        out = tmp_path / f"w{w}.pt"
        train_ncps(TrainConfig([str(SAMPLE)], "cnn_dncp_v2", str(out), mode="sequence", seq_len=8, carry=2, epochs=3,
                               max_items=32, batch=8, lr=1e-2, init=str(frame_model), freeze_trunk=True,
                               keep_init=False, distill=w, teacher=str(teacher) if w else "", progress=False),
                   features_cache)
        net, record = load_model(out)
        gap[w] = whole_segment_mse(net, seg, nominal_dt_s([rec]), True)
        assert record["provenance"].get("distill", 0.0) == w
    assert read_record(tmp_path / "w1.0.pt")["provenance"]["teacher"] == str(teacher)
    assert gap[1.0] < gap[0.0], gap
    base = dict(mode="sequence", init=str(frame_model), freeze_trunk=True, progress=False)
    other = save_model(tmp_path / "other.pt", DriveNet("cnn_dncp_v2").eval(), time_unit="frame",
                       nominal_dt_s=1 / 15, provenance={"source": "test"})
    stateful = tmp_path / "w1.0.pt"
    for kw, why in (({"distill": 0.5}, "go together"), ({"teacher": str(teacher)}, "go together"),
                    ({"distill": 1.5, "teacher": str(teacher)}, "go together"),
                    ({"distill": 0.5, "teacher": str(other)}, "reads another CNN"),
                    ({"distill": 0.5, "teacher": str(stateful)}, "must be a frame model")):
        with pytest.raises(ValueError, match=why):
            train_ncps(TrainConfig([str(SAMPLE)], "cnn_dncp_v2", str(tmp_path / "x.pt"), **base, **kw), features_cache)
