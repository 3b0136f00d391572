"""StopRequest: a stop signal is recorded, never raised; repeats counted; ignored at the end."""

import signal

from msbs_ros_common.shutdown import deferred_main, StopRequest


def test_a_stop_signal_sets_the_request_without_raising_and_repeats_are_counted():
    before = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    stop = StopRequest().install()
    try:
        assert not stop.requested and stop.first_signal() is None
        signal.raise_signal(signal.SIGTERM)        # no exception here: only recorded
        assert stop.requested
        signal.raise_signal(signal.SIGINT)
        signal.raise_signal(signal.SIGINT)
        assert stop.signals == ['SIGTERM', 'SIGINT', 'SIGINT']
        assert stop.first_signal() == 'SIGTERM'
    finally:
        stop.restore()
    assert {sig: signal.getsignal(sig) for sig in before} == before


def test_after_the_cleanup_stop_signals_are_ignored_for_the_rest_of_the_process():
    before = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    stop = StopRequest().install()
    try:
        stop.ignore_from_now()
        assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
        assert signal.getsignal(signal.SIGTERM) is signal.SIG_IGN
        signal.raise_signal(signal.SIGINT)         # ignored: the test process lives on
        assert not stop.requested
    finally:
        for sig, handler in before.items():
            signal.signal(sig, handler)


def test_the_deferred_entry_point_imports_the_module_only_when_run(monkeypatch):
    import msbs_ros_common.shutdown as shutdown
    calls = []
    monkeypatch.setattr(shutdown, 'process_stop_request', lambda: calls.append('stop'))
    main = deferred_main('json', 'dumps')
    assert calls == []
    assert main([1]) == '[1]' and calls == ['stop']
