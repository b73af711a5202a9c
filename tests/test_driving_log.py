import math
import subprocess
import sys

import cv2
import numpy as np
import pytest

from recordings.logs.driving_log import (DrivingLogError, DrivingLogWriter, image_name, read_driving_log,
                                    timestamp_from_name)
from tests.conftest import ROOT, SAMPLE, UDACITY, need, synthetic_jpeg

NAMES = ["center_2020_05_09_22_16_18_016.jpg", "center_2020_05_09_22_16_18_100.jpg",
         "center_2020_05_09_22_16_18_187.jpg"]


def make_log(tmp_path, text, names=NAMES):
    (tmp_path / "IMG").mkdir(exist_ok=True)
    for n in names:
        (tmp_path / "IMG" / n).write_bytes(synthetic_jpeg(1))
        (tmp_path / "IMG" / n.replace("center", "left")).write_bytes(synthetic_jpeg(2))
    (tmp_path / "driving_log.csv").write_text(text)
    return tmp_path


def test_windows_paths_with_spaces_no_header_and_scientific_notation(tmp_path):
    rows = [f"C:\\Users\\me\\my data\\IMG\\{n},C:\\Users\\me\\my data\\IMG\\{n.replace('center', 'left')},"
            f"C:\\Users\\me\\my data\\IMG\\{n.replace('center', 'right')},7.843922E-05,0.5,0,30.19\n" for n in NAMES]
    log = read_driving_log(make_log(tmp_path, "".join(rows)))
    assert len(log) == 3 and not log.header
    f = log.frames[0]
    assert f.center == tmp_path / "IMG" / NAMES[0]
    assert f.left == tmp_path / "IMG" / NAMES[0].replace("center", "left")
    assert f.right is None  # no such file
    assert f.steering == pytest.approx(7.843922e-05) and f.speed_mph == pytest.approx(30.19)


def test_header_relative_paths_comma_space_and_blank_lines(tmp_path):
    text = "center,left,right,steering,throttle,brake,speed\n\n" + "".join(
        f"IMG/{n}, IMG/{n.replace('center', 'left')}, IMG/{n.replace('center', 'right')}, -0.25, 0.9, 0, 9.5\n\n"
        for n in NAMES)
    log = read_driving_log(make_log(tmp_path, text))
    assert log.header and len(log) == 3
    assert [f.steering for f in log.frames] == [-0.25] * 3
    assert log.frames[2].line == 7  # lines are counted as in the file


def test_macos_and_linux_paths(tmp_path):
    text = (f"/Users/me/Desktop/run one/IMG/{NAMES[0]},,,0.1,0,0,1\n"
            f"/home/me/run/IMG/{NAMES[1]},,,0.2,0,0,1\n")
    log = read_driving_log(make_log(tmp_path, text))
    assert [f.center.name for f in log.frames] == NAMES[:2]


def test_timestamps_from_names():
    t0, t1 = timestamp_from_name(NAMES[0]), timestamp_from_name(NAMES[1])
    assert t1 - t0 == pytest.approx(0.084, abs=1e-6)
    assert timestamp_from_name("frame.jpg") is None
    assert image_name("C:\\a b\\IMG\\x.jpg") == "x.jpg" and image_name(" IMG/y.jpg") == "y.jpg"


def test_missing_images_are_counted_and_named(tmp_path, caplog):
    text = "".join(f"IMG/{n},,,0,0,0,1\n" for n in NAMES + ["center_gone_1.jpg", "center_gone_2.jpg"])
    log = read_driving_log(make_log(tmp_path, text))
    assert len(log) == 3 and log.missing == ["center_gone_1.jpg", "center_gone_2.jpg"]
    assert "2 rows name images missing" in caplog.text and "center_gone_1.jpg" in caplog.text


@pytest.mark.parametrize("bad,match", [("IMG/a.jpg,,,0,0\n", "expected 7 fields"),
                                       ("IMG/a.jpg,,,zero,0,0,1\n", "must be numbers")])
def test_malformed_rows_name_their_line(tmp_path, bad, match):
    text = f"IMG/{NAMES[0]},,,0,0,0,1\n" + bad
    with pytest.raises(DrivingLogError, match=rf"driving_log.csv:2: .*{match}"):
        read_driving_log(make_log(tmp_path, text))


def test_not_a_recording(tmp_path):
    with pytest.raises(DrivingLogError, match="no driving_log.csv"):
        read_driving_log(tmp_path)


def test_writer_round_trip_and_unique_names(tmp_path):
    from datetime import datetime, timezone

    when = datetime(2026, 3, 1, 10, 0, 0, 5000, tzinfo=timezone.utc)
    with DrivingLogWriter(tmp_path / "rec") as w:
        for i in range(3):  # the same millisecond three times
            w.write(synthetic_jpeg(i), 0.1 * i, 0.5, 9.0, when=when)
    log = read_driving_log(tmp_path / "rec")
    assert len({f.center.name for f in log.frames}) == 3
    assert [f.steering for f in log.frames] == pytest.approx([0.0, 0.1, 0.2])
    assert all(cv2.imread(str(f.center)).shape == (160, 320, 3) for f in log.frames)


def test_sample_recording_is_what_the_generator_makes(tmp_path):
    """The sample .ci/install wrote is the generator's. Two processes that write it at once (as
    pytest's workers can) leave one whole copy and no partial folder."""
    shipped = read_driving_log(SAMPLE)
    code = "import sys; from recordings.sample import ensure_sample; ensure_sample(sys.argv[1])"
    writers = [subprocess.Popen([sys.executable, "-c", code, str(tmp_path / "s")], cwd=ROOT) for _ in range(2)]
    assert [w.wait(timeout=180) for w in writers] == [0, 0]
    assert [p.name for p in tmp_path.iterdir()] == ["s"]
    made = read_driving_log(tmp_path / "s")
    assert len(shipped) == len(made) == 150
    assert [f.steering for f in shipped.frames] == [f.steering for f in made.frames]
    assert [f.center.name for f in shipped.frames] == [f.center.name for f in made.frames]
    assert all(f.left is not None and f.right is not None for f in shipped.frames)
    a = cv2.imread(str(shipped.frames[40].center)).astype(int)
    b = cv2.imread(str(made.frames[40].center)).astype(int)
    assert np.abs(a - b).mean() < 1.0
    steering = np.array([f.steering for f in shipped.frames])
    assert steering.min() < -0.2 and steering.max() > 0.2  # drifts and recoveries both ways
    dt = np.diff([f.timestamp_s for f in shipped.frames])
    assert np.allclose(dt, 1 / 15, atol=0.002)


@pytest.mark.parametrize("name,rows", [("lake_curves", 585), ("lake_recover", 812)])
def test_shared_lake_logs(name, rows):
    log = read_driving_log(need(UDACITY / name))
    assert len(log) == rows and not log.missing and not log.header
    assert all(f.left is not None and f.right is not None for f in log.frames)
    assert all(math.isfinite(f.timestamp_s) for f in log.frames)


def test_public_recordings_read_whole():
    """The 8 public lake recordings (skipped where they are not under BIDIL_PUBLIC_DATA): every
    row read, with its three cameras, whatever the separator style or the recording OS."""
    from recordings.logs.public import PUBLIC_RECORDINGS, found

    present = found()
    if not present:
        pytest.skip("the public recordings are not present (see recordings/logs/public.py)")
    for rec, path in present:
        log = read_driving_log(path)
        assert len(log) == rec.rows and not log.missing and log.decimal_mark == ".", rec.repo
        assert all(f.left is not None and f.right is not None for f in log.frames), rec.repo
    if len(present) == len(PUBLIC_RECORDINGS):
        assert sum(r.rows for r in PUBLIC_RECORDINGS) == 41_578
