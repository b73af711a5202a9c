"""The front door: every relative link in README.md and docs/ resolves (files, and #anchors to
headings), every console script is named in the README, and the README stays short."""

import re
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")


def anchors(page: Path) -> set[str]:
    """GitHub's heading anchors: lower case, punctuation dropped, spaces to hyphens."""
    out = set()
    for line in page.read_text().splitlines():
        if line.startswith("#"):
            title = line.lstrip("#").strip().lower()
            out.add(re.sub(r"[^\w\- ]", "", title).replace(" ", "-"))
    return out


def test_every_relative_link_resolves():
    assert len(PAGES) >= 8
    broken = []
    for page in PAGES:
        for target in LINK.findall(page.read_text()):
            if re.match(r"[a-z]+:", target):
                continue  # http(s), mailto: not checked here
            path, _, anchor = target.partition("#")
            dest = (page.parent / path).resolve() if path else page
            if not dest.exists():
                broken.append(f"{page.name}: {target} (no such file)")
            elif anchor and dest.suffix == ".md" and anchor not in anchors(dest):
                broken.append(f"{page.name}: {target} (no such heading)")
    assert not broken, broken


def test_every_console_script_is_named_in_the_readme():
    scripts = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]
    readme = (ROOT / "README.md").read_text()
    assert not [s for s in scripts if f"`{s}" not in readme]


def test_the_readme_is_short_and_its_images_exist():
    readme = (ROOT / "README.md").read_text()
    assert len(readme.splitlines()) <= 120
    images = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", readme)
    assert images and all((ROOT / i).stat().st_size > 10_000 for i in images)


def test_every_python_dash_m_in_the_docs_names_a_runnable_module():
    import importlib.util

    pages = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
    names = {m for p in pages for m in re.findall(r"python -m ([A-Za-z_][\w.]*)", p.read_text())}
    assert {"recordings.experiments.world_validation", "models.experiments.lodo"} <= names
    for name in sorted(names - {"pytest"}):
        spec = importlib.util.find_spec(name)
        assert spec is not None and spec.origin and spec.origin.endswith(".py"), name
        source = Path(spec.origin).read_text()
        assert '__name__ == "__main__"' in source or spec.origin.endswith("__main__.py"), f"{name} has no main"


def test_every_docs_page_is_a_reference_of_at_most_500_lines():
    long = {p.name: n for p in PAGES[1:] if (n := len(p.read_text().splitlines())) > 500}
    assert not long and (ROOT / "docs" / "experiments.md").read_text().count("\n") <= 400, long


def test_no_figure_is_named_by_a_session():
    """A figure is named by its date, commit and command; the words "session N" trace to nothing.
    Every text file of the repository is read, and the provenance of every shipped model file."""
    from models.checkpoint import read_record

    word = re.compile(r"\bsessions?" + r"\s+[0-9]", re.IGNORECASE)
    skip = {".git", ".venv", "sample", "__pycache__", "bidil_drive.egg-info"}
    found = []
    for path in ROOT.rglob("*"):
        if skip & set(path.relative_to(ROOT).parts) or not path.is_file() or path.suffix in {".pt", ".png", ".jpg"}:
            continue
        try:
            text = path.read_text()
        except (UnicodeDecodeError, OSError):
            continue
        found += [f"{path.relative_to(ROOT)}: {m.group(0)!r}" for m in word.finditer(text)]

    def strings(value):
        if isinstance(value, dict):
            for v in value.values():
                yield from strings(v)
        elif isinstance(value, list):
            for v in value:
                yield from strings(v)
        elif isinstance(value, str):
            yield value

    for model in sorted((ROOT / "models" / "pretrained").glob("*.pt")):
        found += [f"{model.name}: {s[:80]!r}" for s in strings(read_record(model).get("provenance", {}))
                  if word.search(s)]
    assert not found, found


def test_every_generated_table_equals_what_its_result_files_give():
    """The tables between <!-- table: NAME --> markers are recordings.experiments.tables' output
    from docs/results/ (rewrite them with `python -m recordings.experiments.tables --write`)."""
    from recordings.experiments import tables

    used = []
    for page in PAGES:
        text = page.read_text()
        used += [m.group(2) for m in tables.BLOCK.finditer(text)]
        _, changed = tables.regenerate(text)
        assert not changed, f"{page.name}: {changed} differ from their files"
    named = [u for u in used if not u.startswith("printed:")]  # the benches' tables: printed:FILE:K
    assert sorted(named) == sorted(tables.TABLES)  # each generated table is in the docs, once
    # a figure edited by hand in a generated table is caught
    page = (ROOT / "README.md").read_text()
    block = next(tables.BLOCK.finditer(page)).group(0)
    figure = re.search(r"\d+\.\d%", block)
    edited = block[:figure.start()] + ("1.0%" if figure.group() != "1.0%" else "2.0%") + block[figure.end():]
    _, changed = tables.regenerate(edited)
    assert changed == ["readme-default"]


def test_no_table_in_the_docs_is_written_by_hand():
    """Every Markdown table of the README and docs/ sits between generated-table markers."""
    from models.results import markdown_tables
    from recordings.experiments import tables

    by_hand = [f"{page.name}: {t['title'][:60]!r}" for page in PAGES
               for t in markdown_tables(tables.BLOCK.sub("", page.read_text()))]
    assert not by_hand, by_hand
