"""Docstring check of this package with ament_pep257 (the ROS 2 linter)."""

from pathlib import Path

from ament_pep257.main import main
import pytest

PACKAGE_DIR = Path(__file__).resolve().parents[1]


@pytest.mark.linter
@pytest.mark.pep257
def test_package_passes_pep257(monkeypatch):
    monkeypatch.chdir(PACKAGE_DIR)
    rc = main(argv=['.', 'test'])
    assert rc == 0, 'Found code style errors / warnings'
