"""make demo with --jobs: scenarios at once, each alone in its domain, bags in scenario order."""

from pathlib import Path
import threading
import time
import types

import pytest

pytest.importorskip('rclpy')

from msbs_bringup import demo  # noqa: E402
from msbs_bringup.run_scenarios import RunResult  # noqa: E402


class _Recorder:
    """A stand-in for run_scenario that notes which domains are in use at the same time."""

    def __init__(self, durations):
        self.durations = durations
        self.lock = threading.Lock()
        self.busy = {}
        self.overlaps = []
        self.domains = {}

    def __call__(self, scenario, *, out_dir, domain_id, params_file, composed, check_domain):
        with self.lock:
            assert domain_id not in self.busy, f'{scenario.name} in the busy domain {domain_id}'
            self.busy[domain_id] = scenario.name
            if len(self.busy) > 1:
                self.overlaps.append(sorted(self.busy.values()))
            self.domains[scenario.name] = domain_id
        assert check_domain is False and composed is True
        time.sleep(self.durations[scenario.name])
        with self.lock:
            del self.busy[domain_id]
        return RunResult(scenario.name, Path(out_dir) / scenario.name, 10, 0.005, 0.0)


def _scenario(name):
    return types.SimpleNamespace(name=name, title=name, duration=1.0)


@pytest.mark.parametrize('jobs', [1, 2, 3])
def test_scenarios_run_jobs_at_a_time_each_alone_in_a_domain_of_the_block(monkeypatch, jobs,
                                                                          tmp_path, capsys):
    # the last scenario is the shortest: with several jobs it finishes before earlier ones
    names = ['a', 'b', 'c', 'd', 'e']
    durations = {'a': 0.3, 'b': 0.2, 'c': 0.25, 'd': 0.2, 'e': 0.05}
    fake = _Recorder(durations)
    monkeypatch.setattr(demo, 'run_scenario', fake)
    monkeypatch.setattr(demo, 'choose_domain_block', lambda size, named: 40)
    monkeypatch.setattr(demo, 'resolve_domain', lambda named: 50)
    args = types.SimpleNamespace(jobs=jobs, domain_id=None, separate=False)
    bags = demo._run_all({n: _scenario(n) for n in names}, names, tmp_path, 'p.yaml', args)
    assert bags == [tmp_path / n for n in names]
    expected = {50} if jobs == 1 else set(range(40, 40 + jobs))
    assert set(fake.domains.values()) == expected
    assert bool(fake.overlaps) == (jobs > 1)
    assert all(len(group) <= jobs for group in fake.overlaps)
    out = capsys.readouterr().out
    if jobs > 1:
        assert f'ROS domains 40-{39 + jobs} (private, chosen free; {jobs} scenarios' in out
    for i, name in enumerate(names, 1):
        assert f'[{i}/5] {name}: 10 steps in' in out


def test_each_bag_is_handed_to_the_analysis_while_the_other_scenarios_still_run(
        monkeypatch, tmp_path):
    names = ['a', 'b', 'c']
    fake = _Recorder({'a': 0.4, 'b': 0.05, 'c': 0.05})
    monkeypatch.setattr(demo, 'run_scenario', fake)
    monkeypatch.setattr(demo, 'choose_domain_block', lambda size, named: 40)
    handed = []

    def on_bag(name, bag):
        with fake.lock:
            handed.append((name, bag, sorted(fake.busy.values())))

    args = types.SimpleNamespace(jobs=2, domain_id=None, separate=False)
    demo._run_all({n: _scenario(n) for n in names}, names, tmp_path, 'p.yaml', args,
                  on_bag=on_bag)
    assert sorted(name for name, _, _ in handed) == names
    assert all(bag == tmp_path / name for name, bag, _ in handed)
    # b and c finish (and are analysed) while a still runs
    assert [name for name, _, _ in handed] == ['b', 'c', 'a']
    assert all('a' in busy for _, _, busy in handed[:2])
