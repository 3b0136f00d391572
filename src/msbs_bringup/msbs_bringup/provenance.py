"""Provenance of a run: the commit of the code that produced it (no rclpy import)."""

import subprocess

__all__ = ['git_commit_of']


def git_commit_of(directory) -> str:
    """
    Return ``git rev-parse HEAD`` of ``directory`` (``-dirty`` appended), else ``unknown``.

    Parameters
    ----------
    directory : str or pathlib.Path
        Any directory inside the work tree.

    """
    try:
        head = subprocess.run(['git', '-C', str(directory), 'rev-parse', 'HEAD'],
                              capture_output=True, text=True, timeout=5.0, check=True)
        commit = head.stdout.strip()
        status = subprocess.run(['git', '-C', str(directory), 'status', '--porcelain',
                                 '--untracked-files=no'],
                                capture_output=True, text=True, timeout=5.0, check=True)
    except (OSError, subprocess.SubprocessError):
        return 'unknown'
    if not commit:
        return 'unknown'
    return commit + ('-dirty' if status.stdout.strip() else '')
