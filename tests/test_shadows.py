import csv
import json

import cv2
import numpy as np
import pytest

from recordings.experiments import shadows
from tests.conftest import UDACITY

LIT, SHADE = (150, 152, 155), (40, 46, 58)  # RGB: grey asphalt in the sun, and in the shadow (sky-lit, bluish)


def frame(shaded_rows: int = 0) -> np.ndarray:
    """A 160 x 320 RGB frame of lit asphalt, its road band's first `shaded_rows` rows in shadow."""
    f = np.empty((160, 320, 3), np.uint8)
    f[:] = LIT
    f[shadows.BAND[0]:shadows.BAND[0] + shaded_rows] = SHADE
    return f


def write_log(root, frames: list[np.ndarray], steering: list[float] | None = None):
    (root / "IMG").mkdir(parents=True)
    lines = []
    for k, f in enumerate(frames):
        name = f"center_2020_10_17_20_36_{10 + k // 10:02d}_{100 * (k % 10):03d}.jpg"
        cv2.imwrite(str(root / "IMG" / name), cv2.cvtColor(f, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, 95])
        lines.append(f"{name},{name},{name},{steering[k] if steering else 0},0.5,0,9\n")
    (root / "driving_log.csv").write_text("".join(lines))
    return root


def test_dark_bluish_asphalt_is_shaded_and_grey_or_green_is_not():
    band = shadows.BAND[1] - shadows.BAND[0]
    assert shadows.shaded_share(frame()) == 0.0
    assert shadows.shaded_share(frame(band // 2)) == pytest.approx(0.5)
    grey_dark = np.full((160, 320, 3), 60, np.uint8)  # dark, but not blue: a dull light, not a shadow
    green = np.zeros((160, 320, 3), np.uint8)
    green[..., 1] = 90
    assert shadows.shaded_share(grey_dark) == shadows.shaded_share(green) == 0.0


def test_departures_are_split_by_a_shaded_frame_in_the_window_before(tmp_path):
    n = 60  # 0.1 s apart: frames 20-24 shaded; departures at frames 22 (in shadow) and 50 (2.6 s after it)
    log = write_log(tmp_path / "log", [frame(40 if 20 <= k < 25 else 0) for k in range(n)])
    shade = shadows.recording_shade(log)
    assert sorted(k for k, v in enumerate(shade.values()) if v > shadows.SHADED) == [20, 21, 22, 23, 24]
    report = tmp_path / "report"
    report.mkdir()
    human = {22, 23, 50, 51}
    with open(report / "report.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["frame", "image", "time_s", "human"])
        for k, name in enumerate(shade):
            w.writerow([k, name, round(0.1 * (k + 1), 1), k in human])
    (report / "summary.json").write_text(json.dumps({"interventions": 2, "autonomy_pct": 66.7, "elapsed_s": 6.0}))
    split = shadows.split_report(report, shade)
    assert (split["interventions"], split["autonomy_pct"], split["elapsed_s"]) == (2, 66.7, 6.0)  # the drive's own sums
    inside, outside = split["in_shadow"], split["out_of_shadow"]
    assert (inside["departures"], outside["departures"]) == (1, 1)
    # in shadow: frames 20 to 44 (2 s after the last shaded one), out of it the other 35; less the two the human drove in each
    assert inside["driven_s"] == pytest.approx(2.3, abs=0.15) and outside["driven_s"] == pytest.approx(3.3, abs=0.15)
    assert inside["per_100s"] > outside["per_100s"]

    out = tmp_path / "shadows.json"
    assert shadows.main([str(log), "--report", str(report), "--json", str(out)]) == 0
    saved = json.loads(out.read_text())
    assert saved["recordings"][0]["shaded_pct"] == pytest.approx(100 * 5 / n, abs=0.1)
    assert saved["reports"][0]["in_shadow"] == inside and "commit" in saved
    with pytest.raises(SystemExit):  # never overwritten
        shadows.main([str(log), "--json", str(out)])
    other = write_log(tmp_path / "other", [frame()] * 3)
    with pytest.raises(SystemExit):  # a report of another recording
        shadows.main([str(other), "--report", str(report)])


def test_a_models_sharp_steering_is_split_by_shadow(tmp_path):
    from models.checkpoint import save_model
    from models.nets import DriveNet

    n = 60  # a sharp bend on frames 15 to 34, frames 20 to 24 of it in shadow
    log = write_log(tmp_path / "log", [frame(40 if 20 <= k < 25 else 0) for k in range(n)],
                    [0.8 if 15 <= k < 35 else 0.0 for k in range(n)])
    model = save_model(tmp_path / "m.pt", DriveNet("cnn").eval())
    got = shadows.sharp_steering(model, log)
    assert got["in_shadow"]["sharp_rows"] == 5 and 10 <= got["out_of_shadow"]["sharp_rows"] <= 15
    assert all(isinstance(got[side]["reproduced"], float) for side in ("in_shadow", "out_of_shadow"))


def test_the_shared_lake_recordings_have_no_cast_shadows():
    lake = UDACITY / "lake_curves"
    if not lake.exists():
        pytest.skip(f"{lake} not present (../shared is optional)")
    shade = shadows.recording_shade(lake)
    assert np.mean([v > shadows.SHADED for v in shade.values()]) < 0.02
