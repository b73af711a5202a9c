"""The package layers and the house rules (issue 23):
- recordings.logs (what a recording is: its formats, pauses and held-out parts, its cameras and the
  path it drove) imports nothing else of the project;
- models and server import nothing of recordings but recordings.logs;
- the worlds live under recordings/worlds, one folder each, and import no training module; the car
  model both drive sits beside them (recordings/worlds/car.py);
- experiments (scripts that print tables) sit in an experiments package, and no library module
  imports one;
- no import circle anywhere in the tree, lazy imports included."""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("models", "server", "recordings")


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def project_imports(path: Path) -> set[str]:
    """The project modules a file imports (anywhere in it, lazy imports included)."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
        else:
            names = []
        out |= {n for n in names if n.split(".")[0] in PACKAGES}
    return out


def files(package: str) -> list[Path]:
    return sorted((ROOT / package).rglob("*.py"))


def graph() -> dict[str, set[str]]:
    """module -> the project modules it imports (a name that is an attribute, not a module, maps
    to its module)."""
    modules = {module_name(f): f for p in PACKAGES for f in files(p)}
    return {m: {n if n in modules else n.rsplit(".", 1)[0] for n in project_imports(f)} & modules.keys() - {m}
            for m, f in modules.items()}


def test_the_log_formats_are_the_low_layer():
    for f in files("recordings/logs"):
        assert not {m for m in project_imports(f) if not m.startswith("recordings.logs")}, f


def test_models_and_server_use_only_the_log_formats_of_recordings():
    for package in ("models", "server"):
        for f in files(package):
            bad = {m for m in project_imports(f) if m.startswith("recordings") and not m.startswith("recordings.logs")}
            assert not bad, (f, bad)


def test_no_import_circle():
    g = graph()
    for start in g:  # a depth-first search from every module, package __init__ edges excluded
        stack, seen = [(start, [start])], set()
        while stack:
            node, path = stack.pop()
            for nxt in g[node]:
                if nxt == start and not start.startswith(nxt + ".") and not nxt.startswith(start + "."):
                    raise AssertionError(" -> ".join(path + [nxt]))
                if nxt not in seen:
                    seen.add(nxt)
                    stack.append((nxt, path + [nxt]))


def test_worlds_sit_under_recordings_worlds_and_import_no_training():
    worlds = ROOT / "recordings" / "worlds"
    assert sorted(p.name for p in worlds.iterdir() if p.is_dir() and p.name != "__pycache__") == ["recorded", "synthetic"]
    assert (worlds / "car.py").is_file()
    for f in files("recordings/worlds"):
        bad = {m for m in project_imports(f) if m.split(".")[0] in ("models", "server")
               and m not in ("models.preprocess", "models.preprocess.read_image")}
        assert not bad, (f, bad)
        climbs = {m for m in project_imports(f) if m.startswith("recordings.") and not m.startswith(
            ("recordings.worlds", "recordings.logs", "recordings.driver"))}
        assert not climbs, (f, climbs)
    for old in ("car.py", "track.py", "render.py", "closed_loop.py", "autonomy.py", "generalisation.py"):
        assert not (ROOT / "recordings" / old).exists(), old


def test_experiments_stand_apart_from_the_library():
    for package in PACKAGES:
        for f in files(package):
            if "experiments" in f.parts:
                continue
            bad = {m for m in project_imports(f) if ".experiments" in m}
            assert not bad, (f, bad)
    names = {f.stem for p in PACKAGES for f in files(f"{p}/experiments") if f.stem != "__init__"} \
        if all((ROOT / p / "experiments").is_dir() for p in ("models", "recordings")) else set()
    assert {"lodo", "pretrain", "autonomy", "generalisation"} <= names


def test_one_driver_for_both_worlds():
    from recordings import driver
    from recordings.worlds.recorded import world as recorded
    from recordings.worlds.synthetic import world as synthetic

    assert synthetic.drive is driver.drive and recorded.Observation is driver.Observation
    for world in (synthetic.TrackWorld, recorded.RecordedWorld):
        assert all(callable(getattr(world, m)) for m in ("observe", "advance", "done"))
