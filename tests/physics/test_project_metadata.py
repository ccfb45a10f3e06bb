"""The project's licence and packaging metadata agree with each other (issue 15, item 9)."""

import tomllib
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def test_licence_file_matches_the_declared_licence():
    meta = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    assert meta["license"] == "BSD-3-Clause"  # an SPDX expression (PEP 639)
    assert meta["license-files"] == ["LICENSE"]
    text = (REPO / "LICENSE").read_text()
    assert text.startswith("BSD 3-Clause License")
    assert "Neither the name of the copyright holder nor the names of its" in text  # clause 3
    # PEP 639: the expression replaces the licence classifiers (setuptools warns when both are given)
    assert not [c for c in meta["classifiers"] if c.startswith("License ::")]


def test_readme_classifiers_and_entry_point():
    meta = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    assert (REPO / meta["readme"]).is_file()
    assert "Programming Language :: Python :: 3.11" in meta["classifiers"]
    module, func = meta["scripts"]["carparam"].split(":")
    import importlib

    assert callable(getattr(importlib.import_module(module), func))


def test_pyproject_is_valid_for_setuptools_without_deprecations():
    """The build backend reads the metadata without an error or a deprecation warning (no build, no install)."""
    import warnings

    from packaging.licenses import canonicalize_license_expression
    from setuptools.config.pyprojecttoml import apply_configuration
    from setuptools.dist import Distribution

    meta = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    assert canonicalize_license_expression(meta["license"]) == "BSD-3-Clause"
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a deprecated licence table or licence classifier fails here
        dist = apply_configuration(Distribution(), REPO / "pyproject.toml")
    assert dist.metadata.license_expression == "BSD-3-Clause"
    assert dist.metadata.long_description_content_type == "text/markdown"


def test_project_urls_are_absolute_web_addresses_if_any():
    """A URL entry must open anywhere: no repository-relative paths, no file: paths of one machine."""
    from urllib.parse import urlparse

    urls = tomllib.loads((REPO / "pyproject.toml").read_text())["project"].get("urls", {})
    bad = {k: v for k, v in urls.items() if urlparse(v).scheme != "https" or not urlparse(v).netloc}
    assert bad == {}
