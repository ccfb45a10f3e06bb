"""The project's licence and packaging metadata agree with each other (issue 15, item 9)."""

import tomllib
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def test_licence_file_matches_the_declared_licence():
    meta = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    assert meta["license"] == {"text": "BSD-3-Clause"}
    text = (REPO / "LICENSE").read_text()
    assert text.startswith("BSD 3-Clause License")
    assert "Neither the name of the copyright holder nor the names of its" in text  # clause 3
    assert "License :: OSI Approved :: BSD License" in meta["classifiers"]


def test_readme_classifiers_and_entry_point():
    meta = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    assert (REPO / meta["readme"]).is_file()
    assert "Programming Language :: Python :: 3.11" in meta["classifiers"]
    module, func = meta["scripts"]["carparam"].split(":")
    import importlib

    assert callable(getattr(importlib.import_module(module), func))
