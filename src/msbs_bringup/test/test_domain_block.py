"""choose_domain_block: a block's domains are listened to at once; busy domains are refused."""

import threading

import pytest

from msbs_bringup import domain as domains


def _fake_probe(monkeypatch, occupied, size):
    barrier = threading.Barrier(size, timeout=10.0)
    probed = []

    def probe(domain_id, wait):
        probed.append(domain_id)
        barrier.wait()          # every probe of a block is in flight before any returns
        return list(occupied.get(domain_id, []))
    monkeypatch.setattr(domains, '_probe', probe)
    return probed


def test_a_named_block_is_refused_naming_the_domain_that_holds_msbs_nodes(monkeypatch):
    probed = _fake_probe(monkeypatch, {11: ['/plant_node']}, size=2)
    with pytest.raises(domains.DomainInUseError, match=r'ROS domain 11 .*/plant_node'):
        domains.choose_domain_block(2, requested=10)
    assert sorted(probed) == [10, 11]


def test_a_named_block_of_foreign_nodes_only_is_used(monkeypatch):
    _fake_probe(monkeypatch, {10: ['/talker']}, size=3)
    assert domains.choose_domain_block(3, requested=10) == 10


def test_a_private_block_skips_blocks_with_any_node(monkeypatch):
    monkeypatch.setattr(domains.os, 'getpid', lambda: 0)
    first = domains.PRIVATE_DOMAINS[0]
    probed = _fake_probe(monkeypatch, {first + 1: ['/talker']}, size=2)
    assert domains.choose_domain_block(2) == first + 2
    assert probed[:2] in ([first, first + 1], [first + 1, first])
