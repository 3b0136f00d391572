"""`make setup` (scripts/setup.sh): idempotent, and a failure names its step and reason."""

import os
from pathlib import Path
import subprocess

REPO = Path(__file__).resolve().parents[1]
SETUP = REPO / 'scripts' / 'setup.sh'


def _run(env_extra):
    env = dict(os.environ, **env_extra)
    return subprocess.run(['bash', str(SETUP)], cwd=REPO, env=env, capture_output=True,
                          text=True, timeout=600)


def test_setup_on_a_set_up_tree_installs_nothing_and_builds_nothing():
    result = _run({})
    assert result.returncode == 0, result.stderr
    assert '[setup] virtualenv up to date' in result.stdout
    assert '[setup] workspace up to date (no package changed)' in result.stdout


def test_a_missing_python_fails_in_the_tool_check_step_with_the_reason(tmp_path):
    result = _run({'MSBS_PYTHON': str(tmp_path / 'no-such-python')})
    assert result.returncode != 0
    assert '[setup] FAILED in step "check tools"' in result.stderr
    assert 'no-such-python' in result.stderr


def test_a_missing_build_tool_fails_before_anything_is_installed(tmp_path):
    # A PATH with python but without cmake: the tool check names cmake.
    bin_dir = tmp_path / 'bin'
    bin_dir.mkdir()
    for tool in ('python3.11', 'python3', 'bash', 'sha256sum', 'cat', 'cut', 'dirname',
                 'env', 'head', 'grep'):
        for directory in os.environ['PATH'].split(os.pathsep):
            candidate = Path(directory) / tool
            if candidate.exists():
                (bin_dir / tool).symlink_to(candidate)
                break
    result = _run({'PATH': str(bin_dir)})
    assert result.returncode != 0
    assert '[setup] FAILED in step "check tools"' in result.stderr
    assert "'cmake' not found" in result.stderr
