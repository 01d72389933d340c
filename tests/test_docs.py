"""The docs stay true to the code: every learn setting, env and predicate is documented."""

from pathlib import Path
import re

from spectrl_dsl import catalog

ROOT = Path(__file__).resolve().parents[1]


def _read(name: str) -> str:
    return (ROOT / "docs" / name).read_text(encoding="utf-8")


def test_language_reference_lists_every_learn_setting():
    text = _read("language.md")
    missing = [key for key in catalog.LEARN_SETTINGS if f"`{key}`" not in text]
    assert not missing, f"docs/language.md does not document: {missing}"


def test_language_reference_lists_every_builtin():
    text = _read("language.md")
    names = [*catalog.ENVIRONMENTS, *catalog.PREDICATES, *catalog.REGIONS,
             *catalog.DISTRIBUTIONS]
    missing = [name for name in names if f"`{name}" not in text]
    assert not missing, f"docs/language.md does not document: {missing}"


def test_relative_links_in_docs_resolve():
    broken = []
    for doc in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", doc.read_text(encoding="utf-8")):
            if "://" in target:
                continue
            if not (doc.parent / target).exists():
                broken.append(f"{doc.relative_to(ROOT)} -> {target}")
    assert not broken, "broken links: " + ", ".join(broken)
