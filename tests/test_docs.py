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
