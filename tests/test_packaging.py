"""Packaging: every package directory of balbot_cli ships in the wheel.

setuptools is given an explicit ``packages`` list in pyproject.toml; a subpackage that is
missing there works in an editable install and in the test suite, but is absent from the
wheel. This test catches that without building one (the wheel itself is built by
tests/test_report.py::test_templates_ship_in_the_wheel_and_load_installed).
"""

from __future__ import annotations

import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "balbot_cli"


def _setuptools() -> dict:
    return tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["tool"]["setuptools"]


def _package_dirs() -> set[str]:
    """Dotted names of balbot_cli and every folder below it that holds Python files or data."""
    found = {"balbot_cli"}
    for d in PKG.rglob("*"):
        if not d.is_dir() or d.name == "__pycache__" or d.name.startswith("."):
            continue
        if any(f.is_file() and f.suffix != ".pyc" for f in d.iterdir()):
            found.add(".".join(d.relative_to(ROOT).parts))
    return found


def test_every_package_directory_is_listed_in_pyproject():
    listed = set(_setuptools()["packages"])
    missing = sorted(_package_dirs() - listed)
    assert not missing, f"add to [tool.setuptools] packages in pyproject.toml: {missing}"


def test_every_listed_package_exists():
    st = _setuptools()
    mapped = st.get("package-dir", {})
    for name in st["packages"]:
        folder = ROOT / mapped[name] if name in mapped else ROOT.joinpath(*name.split("."))
        assert folder.is_dir(), f"pyproject.toml lists {name}, but {folder} does not exist"
        if any(folder.glob("*.py")):  # a code package (not a data folder such as balbot_cli.data)
            assert (folder / "__init__.py").is_file(), f"{name} has no __init__.py"


def test_the_type_marker_ships():
    """PEP 561: ``py.typed`` is in the package and in its package data."""
    assert (PKG / "py.typed").is_file()
    assert "py.typed" in _setuptools()["package-data"]["balbot_cli"]
