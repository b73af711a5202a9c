"""Driving logs recorded on a comma-decimal machine (C#'s string.Format in a German, French, ...
locale): read exactly with ", " between fields, resolved row by row with ",", refused where a
row is truly ambiguous; and bidil-drive --record writes "." decimals whatever the locale."""

import csv
import locale
import os
import sys

import pytest

from recordings.logs.driving_log import DrivingLogError, DrivingLogWriter, parse_numbers, read_driving_log
from tests.conftest import SAMPLE, UDACITY, need, synthetic_jpeg
from tests.test_server import FRAMES, drive

COMMA_LOCALE = "de_DE.UTF-8"
# sdc-issue-reports #170, from a French Ubuntu machine
ISSUE_170 = ("/home/merriaux/udacity/lesson14/simulator-linux/data/IMG/center_2016_11_24_08_11_00_780.jpg, "
             "/home/merriaux/udacity/lesson14/simulator-linux/data/IMG/left_2016_11_24_08_11_00_780.jpg, "
             "/home/merriaux/udacity/lesson14/simulator-linux/data/IMG/right_2016_11_24_08_11_00_780.jpg, "
             "-0,08581576, 0,1286689, 0, 12,1822")


def tokens(numbers: str) -> list[str]:
    """The fields after the paths as read_driving_log hands them to parse_numbers (after ", ")."""
    return next(csv.reader([" " + numbers]))


def one_row_log(tmp_path, rows: list[str]):
    """A recording whose rows name one real image (the numbers are what is under test)."""
    (tmp_path / "IMG").mkdir(exist_ok=True)
    (tmp_path / "IMG" / "center_2016_11_24_08_11_00_780.jpg").write_bytes(synthetic_jpeg(0))
    (tmp_path / "driving_log.csv").write_text("".join(r + "\n" for r in rows))
    return tmp_path


def csharp(number: str) -> str:
    """A number as C#'s float.ToString() writes it: up to 7 significant digits, no trailing zeros,
    E-notation below 1E-04 (Python's G format has the same rules)."""
    return f"{float(number):.7G}"


def csharp_copy(src, dest, sep: str, decimal: str, as_written: bool = False):
    """dest: the recording src as the simulator writes it on a machine whose decimal mark is
    `decimal`, fields joined by `sep`; IMG/ is a link to src's images. as_written: keep each
    number's text as the simulator wrote it in src (real logs: C# wrote them) instead of
    formatting it as C#'s default does."""
    dest.mkdir()
    (dest / "IMG").symlink_to(src / "IMG")
    out = []
    for row in csv.reader(open(src / "driving_log.csv", newline="")):
        row = [c.strip() for c in row]
        out.append(sep.join(row[:3] + [(c if as_written else csharp(c)).replace(".", decimal) for c in row[3:]]) + "\n")
    (dest / "driving_log.csv").write_text("".join(out))
    return dest


def test_the_row_from_issue_170(tmp_path):
    log = read_driving_log(one_row_log(tmp_path, [ISSUE_170]))
    f = log.frames[0]
    assert (f.steering, f.throttle, f.brake, f.speed_mph) == (-0.08581576, 0.1286689, 0.0, 12.1822)
    assert log.decimal_mark == ","


@pytest.mark.parametrize("sep", [", ", ","])
@pytest.mark.parametrize("source", ["sample", "lake_curves", "lake_recover"])
def test_comma_copies_of_real_logs_read_to_the_same_values(tmp_path, sep, source):
    src = SAMPLE if source == "sample" else need(UDACITY / source)
    dot = read_driving_log(csharp_copy(src, tmp_path / "dot", sep, "."))
    comma = read_driving_log(csharp_copy(src, tmp_path / "comma", sep, ","))
    assert len(comma) == len(dot) == len(read_driving_log(src)) and dot.decimal_mark == "."
    assert comma.decimal_mark == ","
    if source != "sample":  # the simulator wrote these: C#'s format is what is in the file
        assert [f.speed_mph for f in dot.frames] == [f.speed_mph for f in read_driving_log(src).frames]
    for a, b in zip(dot.frames, comma.frames):
        assert (a.steering, a.throttle, a.brake, a.speed_mph) == (b.steering, b.throttle, b.brake, b.speed_mph)
        assert a.center.name == b.center.name and a.line == b.line


@pytest.mark.parametrize("numbers,expected", [
    ("0,1,0,9,291828", (0.0, 1.0, 0.0, 9.291828)),          # the issue's row: not 0, 1, 0, 9
    ("-0,08581576,0,1286689,0,12,1822", (-0.08581576, 0.1286689, 0.0, 12.1822)),
    ("0,0,0,7,843922E-05", (0.0, 0.0, 0.0, 7.843922e-05)),    # C#'s E-notation
    ("0,0,0,7,90E-05", (0.0, 0.0, 0.0, 7.9e-05)),             # as seen in a real log
    ("-1,1,0,1E-05", (-1.0, 1.0, 0.0, 1e-05)),
    ("0,25,0,3,0,30,19", (0.25, 0.3, 0.0, 30.19)),
    ("0,0,0,0", (0.0, 0.0, 0.0, 0.0)),
])
def test_comma_rows_resolved_from_the_format(numbers, expected):
    values, mark = parse_numbers(next(csv.reader([numbers])))
    assert values == expected


def test_comma_space_rows_are_read_exactly():
    # "0, 0,9, 12,5": ", " marks every field, so 0,9 is a decimal even though 0 and 9 would fit
    assert parse_numbers(tokens("0, 0,9, 0, 12,5")) == ((0.0, 0.9, 0.0, 12.5), ",")
    assert parse_numbers(tokens("7,843922E-05, 1, 0, 30,19")) == ((7.843922e-05, 1.0, 0.0, 30.19), ",")


@pytest.mark.parametrize("numbers,match", [
    ("-0,23,0,0,9,29", r"ambiguous.*-0\.23 0 0 9\.29; -0\.23 0 0\.9 29"),  # 9.29 mph, or braking at 29 mph
    ("0,1,0,0,9,5", r"ambiguous.*0\.1 0 0 9\.5; 0\.1 0 0\.9 5"),
])
def test_ambiguous_rows_are_refused_with_their_line(tmp_path, numbers, match):
    name = "center_2016_11_24_08_11_00_780.jpg"
    rows = [f"IMG/{name},,,0,1,0,9.5", f"IMG/{name},,,{numbers}"]
    with pytest.raises(DrivingLogError, match=rf"driving_log.csv:2: .*{match}"):
        read_driving_log(one_row_log(tmp_path, rows))


@pytest.mark.parametrize("numbers,match", [
    ("0.1,0,0,1,5", "decimal points"),         # a dot row with a fifth field: never truncated
    ("0,1,0,9,5,7,3,2,1", "parts"),             # too many pieces for four numbers
    ("0,99,0,0,99", "fits their ranges"),       # 99 mph or a throttle of 99: nothing fits
    ("0,1,0", "expected 7 fields"),
])
def test_rows_that_do_not_resolve_are_errors(tmp_path, numbers, match):
    name = "center_2016_11_24_08_11_00_780.jpg"
    with pytest.raises(DrivingLogError, match=rf"driving_log.csv:1: (.*){match}"):
        read_driving_log(one_row_log(tmp_path, [f"IMG/{name},,,{numbers}"]))


def test_comma_copies_of_the_public_recordings(tmp_path):
    """Every row of the 8 public recordings (where present), as their simulators wrote it but
    with decimal commas, in both styles, reads back to the same values: none is ambiguous."""
    from recordings.logs.public import found

    present = found()
    if not present:
        pytest.skip("the public recordings are not present (see recordings/logs/public.py)")
    rows = 0
    for k, (_, path) in enumerate(present):
        dot = read_driving_log(path)
        for style, sep in (("space", ", "), ("plain", ",")):
            comma = read_driving_log(csharp_copy(path, tmp_path / f"{style}{k}", sep, ",", as_written=True))
            assert [(f.steering, f.throttle, f.brake, f.speed_mph) for f in comma.frames] == \
                   [(f.steering, f.throttle, f.brake, f.speed_mph) for f in dot.frames]
        rows += len(dot)
    assert rows == sum(r.rows for r, _ in present)


def test_mixed_files_are_read_row_by_row(tmp_path, caplog):
    name = "center_2016_11_24_08_11_00_780.jpg"
    rows = [f"IMG/{name},,,-0.25,1,0,9.5", f"IMG/{name}, , , -0,25, 1, 0, 9,5", f"IMG/{name},,,-0,25,1,0,9,125"]
    log = read_driving_log(one_row_log(tmp_path, rows))
    assert [(f.steering, f.speed_mph) for f in log.frames] == [(-0.25, 9.5), (-0.25, 9.5), (-0.25, 9.125)]
    assert log.decimal_mark == "mixed"
    assert caplog.text.count("decimal commas") == 1  # reported once for the log


def comma_locale_or_skip() -> str:
    before = locale.setlocale(locale.LC_NUMERIC)
    try:
        locale.setlocale(locale.LC_NUMERIC, COMMA_LOCALE)
    except locale.Error:
        if os.environ.get("CI"):
            pytest.fail(f"CI must generate the {COMMA_LOCALE} locale (see .ci/run)")
        pytest.skip(f"the {COMMA_LOCALE} locale is not generated here (localedef -i de_DE -f UTF-8 de_DE.UTF-8)")
    finally:
        locale.setlocale(locale.LC_NUMERIC, before)
    return COMMA_LOCALE


def test_writer_writes_dot_decimals_under_a_comma_locale(tmp_path):
    name = comma_locale_or_skip()
    before = locale.setlocale(locale.LC_ALL)  # restored after: other tests decode UTF-8 output
    try:
        locale.setlocale(locale.LC_ALL, name)
        assert locale.str(1.5) == "1,5"  # the locale is in force
        with DrivingLogWriter(tmp_path / "rec", absolute_paths=False) as w:
            w.write(synthetic_jpeg(0), -0.125, 0.5, 12.25)
    finally:
        locale.setlocale(locale.LC_ALL, before)
    row = (tmp_path / "rec" / "driving_log.csv").read_text().strip()
    assert row.endswith(",-0.125000,0.500000,0.000000,12.250000")


def test_bidil_drive_record_writes_dot_decimals_under_a_comma_locale(tmp_path, model_file):
    from recordings.replay import drive_server

    name = comma_locale_or_skip()
    # the server with the comma locale in force for the whole process, as a localised host sets it
    command = [sys.executable, "-c", "import locale, sys; locale.setlocale(locale.LC_ALL, '');"
               "assert locale.localeconv()['decimal_point'] == ','; from server.cli import main; main(sys.argv[1:])"]
    env_before = dict(os.environ)
    os.environ["LC_ALL"] = name
    try:
        with drive_server([str(model_file), "--record", str(tmp_path / "rec")], command=command) as s:
            replies = drive(s.url, FRAMES[:5], speeds=[9.5, 10.25, 11.0, 12.125, 13.5])
    finally:
        os.environ.clear()
        os.environ.update(env_before)
    text = (tmp_path / "rec" / "driving_log.csv").read_text()
    assert len(text.splitlines()) == 5 and all(len(r.split(",")) == 7 for r in text.splitlines())
    log = read_driving_log(tmp_path / "rec")
    assert log.decimal_mark == "." and [f.speed_mph for f in log.frames] == [9.5, 10.25, 11.0, 12.125, 13.5]
    assert [round(f.steering, 6) for f in log.frames] == [round(float(s), 6) for s, _ in replies]
