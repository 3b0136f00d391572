"""Style check of this package with ament_flake8 (the ROS 2 linter)."""

from pathlib import Path

from ament_flake8.main import main_with_errors
import pytest

PACKAGE_DIR = Path(__file__).resolve().parents[1]


@pytest.mark.flake8
@pytest.mark.linter
def test_package_passes_flake8(monkeypatch):
    monkeypatch.chdir(PACKAGE_DIR)
    rc, errors = main_with_errors(argv=[])
    assert rc == 0, 'Found %d code style errors / warnings:\n' % len(errors) + '\n'.join(errors)
