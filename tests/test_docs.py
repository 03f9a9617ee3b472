"""The README documents the scenario format key by key, generated from the one schema."""

from __future__ import annotations

from heli_ptc.codegen.__main__ import README_BEGIN, README_END, readme_with_schema
from heli_ptc.models.scenario import SCHEMA


def test_readme_scenario_table_is_current(root):
    text = (root / "README.md").read_text(encoding="utf-8")
    assert README_BEGIN in text and README_END in text
    assert readme_with_schema(text) == text, "run: .venv/bin/python -m heli_ptc.codegen schema --update-readme"
    for k in SCHEMA:
        assert f"| `{k.path}` |" in text


def test_readme_has_the_two_setup_commands(root):
    text = (root / "README.md").read_text(encoding="utf-8")
    assert "make demo" in text and "make test" in text
    ci = (root / ".ci" / "run").read_text()
    assert "make test" in ci
