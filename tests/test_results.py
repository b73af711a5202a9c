"""Results as data (models/results.py): each result file names its commit, date,
machine and command, is never overwritten, and a bench's printed tables come back as rows."""

import json
import subprocess
import sys

import pytest

from models.results import PrintedTables, markdown_tables, stamp, write_results
from tests.conftest import ROOT


def test_a_result_file_is_stamped_and_never_overwritten(tmp_path):
    s = stamp(["--x", "1"])
    assert set(s) == {"commit", "date", "machine", "command"} and s["command"].endswith("--x 1")
    assert s["commit"] != "unknown" or not (ROOT / ".git").exists()
    path = write_results(tmp_path / "r.json", {"rows": [1]}, s)
    assert json.loads(path.read_text()) == {**s, "rows": [1]}
    with pytest.raises(FileExistsError):
        write_results(path, {"rows": [2]})
    assert json.loads(path.read_text())["rows"] == [1]


def test_printed_markdown_tables_are_read_back_with_their_titles():
    text = ("machine: x\n\nLTC step (ms)\n| wiring | p50 |\n|---|---|\n| a | 1.0 |\n| b | 2.5 |\n"
            "not a table\n| k |\n|---|\n| v |\n")
    assert markdown_tables(text) == [
        {"title": "LTC step (ms)", "head": ["wiring", "p50"], "rows": [["a", "1.0"], ["b", "2.5"]]},
        {"title": "not a table", "head": ["k"], "rows": [["v"]]}]


def test_a_bench_run_with_json_writes_what_it_printed(tmp_path):
    out = tmp_path / "bench.json"
    script = tmp_path / "bench.py"
    script.write_text("from models.results import PrintedTables\n"
                      "import sys\n"
                      "with PrintedTables.from_argv():\n"
                      "    assert sys.argv[1:] == ['--n', '3'], sys.argv  # --json is taken out\n"
                      "    print('speed\\n| n | frames/s |\\n|---|---|\\n| 3 | 42 |')\n")
    r = subprocess.run([sys.executable, str(script), "--json", str(out), "--n", "3"], capture_output=True, text=True,
                       cwd=ROOT, timeout=60)
    assert r.returncode == 0, r.stderr
    assert "| 3 | 42 |" in r.stdout  # still printed
    data = json.loads(out.read_text())
    assert data["tables"] == [{"title": "speed", "head": ["n", "frames/s"], "rows": [["3", "42"]]}]
    assert data["command"].endswith(f"--json {out} --n 3") and data["date"]
    with pytest.raises(FileExistsError):
        PrintedTables(out)
