"""Repository-wide pytest options: ``--run-slow`` enables the tests marked ``slow``."""

import pytest


def pytest_addoption(parser):
    """Add ``--run-slow`` (long variants, e.g. the 10-minute run of tests/reliability)."""
    parser.addoption('--run-slow', action='store_true', default=False,
                     help='also run the tests marked slow (long-running variants)')


def pytest_collection_modifyitems(config, items):
    """Skip the tests marked ``slow`` unless ``--run-slow`` is given."""
    if config.getoption('--run-slow'):
        return
    skip = pytest.mark.skip(reason='slow: run with --run-slow')
    for item in items:
        if 'slow' in item.keywords:
            item.add_marker(skip)
