"""The generalisation table (recordings/experiments/domains.py), CI-sized: bidil-sim cells through
a real bidil-drive, a recorded-world group clean and perturbed beside its ceiling, the results
kept as each cell ends and a rerun continuing them."""

import json

import pytest

from models.defaults import DEFAULT_MODEL
from recordings.experiments.domains import main as domains_main
from tests.conftest import SAMPLE


@pytest.mark.slow
def test_the_table_drives_its_cells_keeps_them_and_continues(tmp_path, capsys):
    work = tmp_path / "work"
    argv = [str(DEFAULT_MODEL), "--names", "default", "--work", str(work), "--tracks", "lake", "--weathers", "day",
            "night", "--seeds", "0", "--max-time", "6", "--recorded", f"sample:lake:all:{SAMPLE}", "--perturb",
            "gamma:2"]
    domains_main(argv)
    out = capsys.readouterr().out
    saved = json.loads((work / "results.json").read_text())
    assert set(saved["sim"]["default"]) == {"lake/day/0", "lake/night/0"}
    day = saved["sim"]["default"]["lake/day/0"]
    assert day["held"] is True and day["time_off_road_s"] == 0.0 and 5.5 <= day["sim_time_s"] <= 6.5
    assert set(saved["recorded"]) == {"sample/clean", "sample/gamma:2"}
    assert saved["recorded"]["sample/clean"]["ceiling"]["autonomy_pct"] == 100.0
    assert {"commit", "date", "machine", "command"} <= set(saved)
    assert "| default | 2/2 | 2/2 |" in out or "| default | 1/2 | 1/2 |" in out
    # a rerun with one more seed drives only the new cells and keeps the old ones as they were
    domains_main(argv[:11] + ["0", "1"] + argv[12:])
    again = json.loads((work / "results.json").read_text())
    assert set(again["sim"]["default"]) == {"lake/day/0", "lake/night/0", "lake/day/1", "lake/night/1"}
    assert again["sim"]["default"]["lake/day/0"] == day
    assert again["command"] == saved["command"] and "--seeds 0 1" in again["continued"][0]["command"]


def test_bad_groups_and_models_are_refused_before_any_drive(tmp_path):
    for bad in (["--recorded", "x:lake:val"], ["--recorded", f"x:moon:val:{SAMPLE}"],
                ["--recorded", f"x:lake:val:{tmp_path}"], ["--perturb", "fog:1"]):
        with pytest.raises(SystemExit):
            domains_main([str(DEFAULT_MODEL), "--work", str(tmp_path / "w"), *bad])
    with pytest.raises(SystemExit):
        domains_main([str(tmp_path / "none.pt"), "--work", str(tmp_path / "w")])
    assert not (tmp_path / "w").exists()
