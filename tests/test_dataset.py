import numpy as np
import pytest

from models.dataset import Recording, WindowDataset, load_recordings, nominal_dt_s, segments, split
from models.preprocess import UDACITY_YUV
from recordings.logs.comma import read_comma, write_comma
from tests.conftest import SAMPLE


def recording(n=40, gap_at=20, cams=("center", "left", "right")):
    t = np.arange(n) * 0.05
    t[gap_at:] += 10.0  # a pause of the recording
    frames = np.random.default_rng(0).integers(0, 255, (n, 160, 320, 3), dtype=np.uint8)
    return Recording("r", UDACITY_YUV, {c: frames for c in cams}, np.arange(n),
                     np.linspace(-0.5, 0.5, n).astype(np.float32), np.full(n, 9.0, np.float32), t)


def test_segments_cut_at_gaps_and_split_holds_out_the_end():
    r = recording()
    assert [(s.lo, s.hi) for s in segments(r, 0, 40)] == [(0, 20), (20, 40)]
    train, val = split([r], 0.25)
    assert [(s.lo, s.hi) for s in train] == [(0, 20), (20, 30)]
    assert [(s.lo, s.hi) for s in val] == [(30, 40)]


def test_windows_never_cross_a_gap():
    r = recording()
    ds = WindowDataset(segments(r, 0, 40), seq_len=8, stride=2, time_unit="second", nominal_dt=0.05)
    for k, start in ds.windows:
        seg = ds.segs[k]
        assert seg.lo <= start and start + 8 <= seg.hi
    x, y, dt = ds[0]
    assert x.shape == (8, 66, 200, 3) and y.shape == dt.shape == (8,)
    assert np.allclose(dt.numpy(), 0.05)
    frame_ds = WindowDataset(segments(r, 0, 40), seq_len=1, time_unit="frame")
    assert len(frame_ds) == 40 and frame_ds[3][2].item() == 1.0


def test_one_augmentation_per_window():
    r = recording(gap_at=40)
    ds = WindowDataset(segments(r, 0, 40), seq_len=16, time_unit="second", nominal_dt=0.05, augment_p=1.0, seed=3)
    for i in range(len(ds)):
        _, y, _ = ds[i]
        k, start = ds.windows[i]
        base = r.steering[start:start + 16]
        # flip, camera and shift are one draw: the label moved by the same rule on every step
        diffs, sums = y.numpy() - base, y.numpy() + base  # unflipped: constant diff; flipped: constant sum
        assert np.allclose(diffs, diffs[0], atol=1e-5) or np.allclose(sums, sums[0], atol=1e-5)
    ds.set_epoch(1)
    assert not all(np.allclose(ds[i][1], WindowDataset(ds.segs, 16, augment_p=1.0, seed=3, time_unit="second",
                                                       nominal_dt=0.05)[i][1]) for i in range(len(ds)))


def test_camera_noise_perturbs_a_share_of_the_windows_every_frame_and_keeps_the_labels():
    """WindowDataset(noise=...): about NOISE_P of the windows have every frame perturbed (seeded
    by the window and the epoch), the others are the clean frames; the labels never change."""
    from models.perturb import NOISE_P, parse_perturbation

    r = recording(n=400, gap_at=400)
    clean = WindowDataset(segments(r, 0, 400), seq_len=4, time_unit="second", nominal_dt=0.05)
    noisy = WindowDataset(clean.segs, seq_len=4, time_unit="second", nominal_dt=0.05, seed=2,
                          noise=parse_perturbation("gaussian:0.1"))
    changed = []
    for i in range(len(clean)):
        (x, y, _), (xn, yn, _) = clean[i], noisy[i]
        assert np.array_equal(y, yn)
        moved = [not np.array_equal(x[t], xn[t]) for t in range(4)]
        assert all(moved) or not any(moved)  # a window is perturbed whole or not at all
        changed.append(moved[0])
    assert abs(np.mean(changed) - NOISE_P) < 0.1
    i = changed.index(True)
    assert np.array_equal(noisy[i][0], noisy[i][0])  # seeded: a perturbed window is perturbed alike again
    noisy.set_epoch(1)
    assert [not np.array_equal(clean[j][0], noisy[j][0]) for j in range(len(clean))] != changed  # drawn afresh


def test_comma_files_first_log_row_labels_and_preprocessing(tmp_path):
    n = 12
    frames = np.random.default_rng(0).integers(0, 255, (n, 3, 160, 320), dtype=np.uint8)
    cam = write_comma(tmp_path, "sunny1", frames, np.arange(n) * 10.0, np.full(n, 10.0))
    c = read_comma(cam)
    assert list(c.labelled) == list(range(n))
    assert np.allclose(c.steering_deg, np.arange(n) * 10.0)  # the first of each frame's 5 rows
    assert np.allclose(c.t[1] - c.t[0], 0.05) and c.speed_mph[0] == pytest.approx(22.369, abs=1e-3)
    assert c.frames[2].shape == (160, 320, 3) and np.array_equal(c.frames[2], frames[2].transpose(1, 2, 0))
    (r,) = load_recordings([cam], comma_scale_deg=100.0)
    assert r.spec["name"] == "comma_rgb" and r.steering[5] == pytest.approx(0.5)
    x, y, dt = WindowDataset(segments(r, 0, n), 4, time_unit="second", nominal_dt=0.05)[0]
    assert x.shape == (4, 80, 120, 3)
    assert load_recordings([tmp_path])[0].name == "sunny1"  # a comma.ai root works too


def test_mixed_sources_are_refused(tmp_path):
    cam = write_comma(tmp_path, "a", np.zeros((4, 3, 160, 320), np.uint8), np.zeros(4), np.zeros(4))
    with pytest.raises(ValueError, match="different preprocessing"):
        load_recordings([SAMPLE, cam])


def test_nominal_dt_of_the_sample():
    assert nominal_dt_s(load_recordings([SAMPLE])) == pytest.approx(1 / 15, abs=0.002)


def test_band_cache_gives_the_same_training_samples_as_full_frames():
    """Caching only rows 55..139 changes no sample: augmentation (shifts, flips, shadows) and the
    crop read nothing outside the band."""
    from dataclasses import replace

    from models.dataset import BandFrames, band_rows

    r = recording(cams=("center", "left", "right"))
    lo, hi = band_rows(UDACITY_YUV)
    assert (lo, hi) == (55, 140)
    banded = replace(r, cameras={c: BandFrames(np.ascontiguousarray(f[:, lo:hi]), lo, 160) for c, f in r.cameras.items()})
    for seq_len in (1, 4):
        full = WindowDataset(segments(r, 0, 40), seq_len, time_unit="second", augment_p=1.0, seed=3)
        band = WindowDataset(segments(banded, 0, 40), seq_len, time_unit="second", augment_p=1.0, seed=3)
        for epoch in range(3):
            full.set_epoch(epoch)
            band.set_epoch(epoch)
            for i in range(len(full)):
                assert all(np.array_equal(a.numpy(), b.numpy()) for a, b in zip(full[i], band[i])), (seq_len, epoch, i)


def test_loader_memory_is_bounded_on_a_10000_frame_recording(tmp_path):
    """Decoding a generated 10,000-row recording into the cache holds one frame at a time: the
    loading process's peak RSS grows by far less than the 1.5 GB that its full frames (or the
    0.8 GB its bands) would take in memory, and the cache holds exactly the bands."""
    import json
    import subprocess
    import sys

    import cv2

    from tests.conftest import ROOT, synthetic_jpeg

    n = 10_000
    rec = tmp_path / "big"
    (rec / "IMG").mkdir(parents=True)
    sources = []
    for k in range(20):  # 20 distinct JPEGs, each named by 500 rows through links
        p = tmp_path / f"src{k}.jpg"
        p.write_bytes(synthetic_jpeg(k))
        sources.append(p)
    rows = []
    for i in range(n):
        name = f"center_2026_01_01_12_{i // 15 // 60 % 60:02d}_{i // 15 % 60:02d}_{int(i % 15 * 66.6):03d}.jpg"
        (rec / "IMG" / name).symlink_to(sources[i % 20])
        rows.append(f"IMG/{name},,,0.1,0.5,0,9.5\n")
    (rec / "driving_log.csv").write_text("".join(rows))
    code = ("import json, resource, sys; from models.dataset import load_udacity; from pathlib import Path; "
            "base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss; r = load_udacity(Path(sys.argv[1])); "
            "f = r.cameras['center']; print(json.dumps({'base': base, 'peak': resource.getrusage(resource.RUSAGE_SELF)"
            ".ru_maxrss, 'len': len(f), 'band': list(f.band.shape), 'file': str(f.band.filename)}))")
    env = {"BIDIL_CACHE": str(tmp_path / "cache"), "PATH": "/usr/bin:/bin"}
    out = subprocess.run([sys.executable, "-c", code, str(rec)], capture_output=True, text=True, cwd=ROOT, env=env,
                         timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    s = json.loads(out.stdout.strip().splitlines()[-1])
    growth_mb = (s["peak"] - s["base"]) / 1024
    assert s["len"] == n and s["band"] == [n, 85, 320, 3]
    assert growth_mb < 150, growth_mb  # one frame at a time, not 800+ MB
    from pathlib import Path

    assert Path(s["file"]).stat().st_size == pytest.approx(n * 85 * 320 * 3, abs=4096)
    # and the cached band is the decoded frame
    from models.dataset import load_udacity

    import os
    os.environ["BIDIL_CACHE"] = str(tmp_path / "cache")
    try:
        frames = load_udacity(rec).cameras["center"]
    finally:
        del os.environ["BIDIL_CACHE"]
    img = cv2.cvtColor(cv2.imread(str(sources[7])), cv2.COLOR_BGR2RGB)
    got = frames[7]
    assert np.array_equal(got[55:140], img[55:140]) and not got[:55].any() and not got[140:].any()


def test_smoothed_labels_stay_within_segments():
    from models.dataset import smoothed

    r = recording(n=40, gap_at=20)
    r.steering[:] = 0.0
    r.steering[10] = 1.0  # a keyboard pulse
    s = smoothed(r, 0.25)  # frames 0.05 s apart: a 5-frame window
    assert s.steering[8:13] == pytest.approx([0.2] * 5) and s.steering[:8].sum() == 0 and s.steering[13:].sum() == 0
    r.steering[19] = 1.0  # the last frame before the gap: its pulse does not reach past it
    s = smoothed(r, 0.25)
    assert s.steering[19] == pytest.approx(1 / 3) and s.steering[20] == 0.0
    assert r.steering[10] == 1.0  # the recording itself is not changed
    assert smoothed(r, 0.0) is r
    long = smoothed(r, 10.0)  # a window longer than the segments: each segment's mean
    assert long.steering[:20] == pytest.approx([2 / 20] * 20) and long.steering[20:] == pytest.approx([0.0] * 20)


def test_smoothed_public_labels(capsys):
    """The skill of 1.5 s-smoothed labels against the raw ones on the public recordings (the
    figure docs/training.md gives): well above 0 and below 1, since keyboard labels are pulses."""
    from models.dataset import smoothed
    from recordings.logs.public import found

    present = found()
    if not present:
        pytest.skip("the public recordings are not present (see recordings/logs/public.py)")
    num = den = 0.0
    for rec in load_recordings([p for _, p in present]):
        y = rec.steering.astype(np.float64)
        num += float(((smoothed(rec, 1.5).steering - y) ** 2).sum())
        den += float((y ** 2).sum())
    skill = 1 - num / den
    with capsys.disabled():
        print(f"\n1.5 s-smoothed labels against the raw ones, {len(present)} public recordings: skill {skill:.1%}")
    assert 0.2 < skill < 0.7


def test_the_frame_cache_keeps_to_its_cap_least_recently_used_first(tmp_path, monkeypatch):
    import os

    from pathlib import Path

    from models.dataset import cache_cap_bytes, decode_all
    from models.preprocess import read_image

    monkeypatch.setenv("BIDIL_CACHE", str(tmp_path / "cache"))
    jpegs = sorted((SAMPLE / "IMG").glob("center_*.jpg"))[:5]
    one = 5 * 10 * 320 * 3 + 128  # five frames of 10 rows, and the .npy header
    monkeypatch.setenv("BIDIL_CACHE_MAX_GB", f"{2.5 * one / 1e9}")  # room for two files
    a = decode_all(jpegs, "a", rows=(0, 10))
    b = decode_all(jpegs, "b", rows=(10, 20))
    files = lambda: sorted((tmp_path / "cache").glob("frames-*.npy"))  # noqa: E731
    assert len(files()) == 2
    first, second = Path(a.band.filename), Path(b.band.filename)
    os.utime(first, (1, 1)), os.utime(second, (2, 2))
    again = decode_all(jpegs, "a", rows=(0, 10))  # a cache hit: a is now the most recently used
    assert Path(again.band.filename) == first
    c = decode_all(jpegs, "c", rows=(20, 30))
    assert files() == sorted([first, Path(c.band.filename)])  # b, the least recently used, went
    assert np.array_equal(b.band[3], read_image(jpegs[3])[10:20])  # a removed file stays readable while open
    monkeypatch.setenv("BIDIL_CACHE_MAX_GB", "0")
    assert cache_cap_bytes() == float("inf")
    monkeypatch.setenv("BIDIL_CACHE_MAX_GB", "lots")
    with pytest.raises(ValueError, match="BIDIL_CACHE_MAX_GB"):
        decode_all(jpegs, "d", rows=(30, 40))
    assert not list((tmp_path / "cache").glob("*.tmp"))
