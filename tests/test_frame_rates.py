"""python -m recordings.experiments.frame_rates: its refusals and its table (the drives themselves
run in tests/test_stateful_fps.py, on the shipped default)."""

import pytest

from models.defaults import DEFAULT_MODEL
from recordings.experiments.frame_rates import main, table
from tests.conftest import SAMPLE


def row(model: str, log: str, diff: float, change: tuple[float, float], departures: tuple[int, int]) -> dict:
    return {"model": model, "log": log, "mean_abs_steering_difference": diff,
            **{f"{f}_fps": {"autonomy_pct": 100.0, "interventions": d, "steering_change_per_s": c}
               for f, c, d in zip((10, 60), change, departures)}}


def test_the_table_has_a_row_per_model_its_logs_side_by_side():
    rows = [row("a.pt", "x", 0.01, (0.1, 0.3), (0, 1)), row("a.pt", "y", 0.02, (0.2, 0.4), (2, 3)),
            row("b.pt", "x", 0.005, (0.03, 0.035), (0, 0))]
    lines = table(rows, {"a.pt": "twin", "b.pt": "stateful"}).splitlines()
    assert len(lines) == 4  # the head, its rule, two models
    assert lines[2] == "| twin | 0.0100 / 0.0200 | 0.100 / 0.200 | 0.300 / 0.400 | 0 / 2 | 1 / 3 |"
    assert lines[3].startswith("| stateful | 0.0050 | 0.030 | 0.035 |")


def test_it_refuses_a_missing_model_or_log_and_an_existing_json(tmp_path, capsys):
    cases = [([str(tmp_path / "none.pt"), "--log", str(SAMPLE)], "none.pt"),
             ([str(DEFAULT_MODEL), "--log", str(tmp_path)], "driving_log.csv"),
             ([str(DEFAULT_MODEL), "--log", str(SAMPLE), "--seconds", "0"], "--seconds")]
    (tmp_path / "old.json").write_text("{}")
    cases.append(([str(DEFAULT_MODEL), "--log", str(SAMPLE), "--json", str(tmp_path / "old.json")], "exists"))
    for argv, says in cases:
        with pytest.raises(SystemExit) as exited:
            main(argv)
        assert exited.value.code == 2 and says in capsys.readouterr().err, says
    assert (tmp_path / "old.json").read_text() == "{}"  # nothing overwritten
