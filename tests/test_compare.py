"""Deciding with confidence (recordings/experiments/compare.py): the paired difference in
departures per 100 s, its bootstrap interval, and the verdict."""

import pytest

from recordings.experiments.compare import paired_difference, runs_units
from recordings.experiments.autonomy import main as autonomy_main
from tests.conftest import SAMPLE


def test_fewer_departures_on_every_unit_is_better_and_the_reverse_worse():
    a = [(1, 100.0), (2, 100.0), (0, 100.0), (1, 100.0)]
    b = [(5, 100.0), (6, 100.0), (4, 100.0), (7, 100.0)]
    c = paired_difference(a, b)
    assert c.difference == pytest.approx(-4.5) and c.high < 0 and c.verdict == "better" and c.units == 4
    assert paired_difference(b, a).verdict == "worse"


def test_mixed_units_are_a_tie_and_the_interval_covers_the_difference():
    a = [(1, 100.0), (6, 100.0), (0, 100.0), (5, 100.0)]
    b = [(4, 100.0), (2, 100.0), (3, 100.0), (2, 100.0)]
    c = paired_difference(a, b)
    assert c.verdict == "tie" and c.low < 0 < c.high and c.low <= c.difference <= c.high


def test_pooling_weights_units_by_their_time():
    c = paired_difference([(10, 1000.0), (0, 10.0)], [(0, 1000.0), (1, 10.0)])
    assert c.difference == pytest.approx(100 * (10 / 1010 - 1 / 1010), abs=1e-3)  # not the mean of the two rates (-4.0)


def test_one_unit_gets_no_verdict_and_unpaired_or_bad_units_are_refused():
    assert paired_difference([(0, 50.0)], [(3, 50.0)]).verdict == "too few units"
    with pytest.raises(ValueError):
        paired_difference([(0, 50.0)], [(3, 50.0), (1, 50.0)])
    with pytest.raises(ValueError):
        paired_difference([(0, 0.0)], [(3, 50.0)])
    assert runs_units([{"interventions": 2, "elapsed_s": 30.5}]) == [(2.0, 30.5)]


def test_the_autonomy_table_compares_its_rows(tmp_path, capsys):
    out = tmp_path / "a.json"
    autonomy_main(["--expert", "--log", str(SAMPLE), str(SAMPLE), "--part", "all", "--speeds", "server",
                   "--against", "expert", "--json", str(out)])
    assert "| the recorded path's expert | 100.0%" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        autonomy_main(["--expert", "--log", str(SAMPLE), "--against", "nobody"])
    with pytest.raises(SystemExit):
        autonomy_main(["--expert", "--log", str(SAMPLE), "--json", str(out)])  # exists: never overwritten


def test_the_command_pairs_drives_log_by_log_across_result_files(tmp_path, capsys):
    import json

    from recordings.experiments.compare import main as compare_main

    def runs(deps):
        return {"server": {"runs": [{"log": f"log{i}", "interventions": d, "elapsed_s": 100.0} for i, d in deps]}}

    (tmp_path / "a.json").write_text(json.dumps({"models": {"A": runs([(0, 1), (1, 0), (2, 2)])}}))
    (tmp_path / "b.json").write_text(json.dumps({"models": {"B": runs([(2, 6), (0, 5), (1, 4), (3, 9)])}}))
    compare_main(["A", "B", str(tmp_path / "a.json"), str(tmp_path / "b.json")])
    out = capsys.readouterr().out
    # paired on log0..log2 (B's log3 has no partner): A 3 in 300 s, B 15 in 300 s
    assert "(server speed, 3 logs): -4.00 departures per 100 s" in out and out.strip().endswith("better")
    with pytest.raises(SystemExit):
        compare_main(["A", "C", str(tmp_path / "a.json"), str(tmp_path / "b.json")])
    # two files with a driver of one name (today's default and the one before): NAME@FILE
    (tmp_path / "new.json").write_text(json.dumps({"models": {"A": runs([(0, 0), (1, 0), (2, 0)])}}))
    compare_main(["A@new", "A@a.json", str(tmp_path / "new.json"), str(tmp_path / "a.json")])
    assert "(server speed, 3 logs): -1.00 departures per 100 s" in capsys.readouterr().out  # 0 against 3 in 300 s
    with pytest.raises(SystemExit):
        compare_main(["A", "A", str(tmp_path / "a.json")])


def test_a_recipes_closing_report_is_a_driver_named_by_its_file(tmp_path, capsys):
    import json

    from recordings.experiments.compare import main as compare_main

    def row(i, d):
        return {"recording": str(tmp_path / f"log{i}"), "departures": d, "seconds": 100.0}

    (tmp_path / "a.json").write_text(json.dumps({"models": {"A": {"server": {"runs": [
        {"log": str(tmp_path / f"log{i}"), "interventions": d, "elapsed_s": 100.0} for i, d in ((0, 3), (1, 4))]}}}}))
    (tmp_path / "mine.report.json").write_text(json.dumps({"rows": [
        row(0, 1), row(1, 0), {"recording": "all lake recordings (pooled)", "departures": 1, "seconds": 200.0}]}))
    compare_main(["mine", "A", str(tmp_path / "mine.report.json"), str(tmp_path / "a.json")])
    out = capsys.readouterr().out  # mine 1 in 200 s against A's 7: the pooled row is not a log
    assert "(server speed, 2 logs): -3.00 departures per 100 s" in out
