"""The package layers: recordings.logs (the formats) imports nothing else of the project; models
and server import nothing of recordings but recordings.logs; the closed-loop driver and the
worlds live in recordings, one world per file."""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def project_imports(path: Path) -> set[str]:
    """The project modules a file imports (anywhere in it, lazy imports included)."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        names = [a.name for a in node.names] if isinstance(node, ast.Import) else \
            [node.module] if isinstance(node, ast.ImportFrom) and node.module and node.level == 0 else []
        out |= {n for n in names if n.split(".")[0] in ("models", "server", "recordings")}
    return out


def files(package: str) -> list[Path]:
    return sorted((ROOT / package).rglob("*.py"))


def test_the_log_formats_are_the_low_layer():
    for f in files("recordings/logs"):
        assert not {m for m in project_imports(f) if not m.startswith("recordings.logs")}, f


def test_models_and_server_use_only_the_log_formats_of_recordings():
    for package in ("models", "server"):
        for f in files(package):
            bad = {m for m in project_imports(f) if m.startswith("recordings") and not m.startswith("recordings.logs")}
            assert not bad, (f, bad)


def test_one_driver_and_a_world_per_file():
    from recordings import driver
    from recordings.worlds import recorded, synthetic

    assert synthetic.drive is driver.drive and recorded.Observation is driver.Observation
    for world in (synthetic.TrackWorld, recorded.RecordedWorld):
        assert all(callable(getattr(world, m)) for m in ("observe", "advance", "done"))
