"""
The ROS domain of a run the project starts by itself (scenario runner, ``make demo``, benchmarks).

A node started by hand (``ros2 run``) lives in the caller's domain, 0 in a plain ROS shell. A
run of the scenario runner must neither drive such a graph nor be driven by it: both use the
same node names (``/plant_node``, ``/controller_node``, ...), so sharing a domain means setting
the other graph's parameters and recording its messages. A run therefore uses

* the domain the user names (``--domain-id`` or ``MSBS_ROS_DOMAIN_ID``), after checking that
  no msbs node is in it already (:class:`DomainInUseError` names them), or else
* a private domain chosen free from :data:`PRIVATE_DOMAINS`, starting at one derived from the
  process id, so concurrent runs start from different ones and skip occupied ones.

Domains 215-232 are the ones above Linux's ephemeral port range (Fast DDS uses the ports
``7400 + 250 * domain`` and up), apart from every fixed domain the project's tests use.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
import os
import time
from typing import Iterable, List, Optional

__all__ = [
    'DISCOVERY_WAIT',
    'DomainInUseError',
    'MSBS_NODE_NAMES',
    'PRIVATE_DOMAINS',
    'choose_domain',
    'choose_domain_block',
    'foreign_msbs_nodes',
    'graph_nodes',
    'refuse_msbs_nodes',
    'requested_domain',
]

#: Domains a run picks from when none is named.
PRIVATE_DOMAINS = range(215, 233)
#: How long a probe listens for the nodes of a domain [s] (discovery on this host takes
#: a few hundred milliseconds).
DISCOVERY_WAIT = 2.0
#: Names of the nodes a run of the project starts (a foreign one in the domain is a collision).
MSBS_NODE_NAMES = ('plant_node', 'sensor_node', 'controller_node', 'recorder_node',
                   'scenario_runner')


class DomainInUseError(RuntimeError):
    """The named ROS domain already holds msbs nodes, or no private domain is free."""


def graph_nodes(node, *, wait: float = DISCOVERY_WAIT) -> List[str]:
    """
    Return the fully qualified names of the other nodes ``node`` discovers in its domain.

    Listens for the whole of ``wait`` seconds: the participants of a domain are discovered one
    after another, so the first node seen says nothing about the others.
    """
    own = (node.get_namespace().rstrip('/') + '/' + node.get_name())
    deadline = time.monotonic() + wait
    names = set()
    while True:
        names |= {(ns.rstrip('/') + '/' + name)
                  for name, ns in node.get_node_names_and_namespaces()}
        if time.monotonic() >= deadline:
            return sorted(names - {own})
        time.sleep(0.05)


def foreign_msbs_nodes(names: Iterable[str]) -> List[str]:
    """Return the names among ``names`` that are msbs nodes (in any namespace)."""
    return [full for full in names if full.rsplit('/', 1)[-1] in MSBS_NODE_NAMES]


def refuse_msbs_nodes(domain_id: int, names: Iterable[str]) -> None:
    """Raise :class:`DomainInUseError` naming the msbs nodes among ``names`` of ``domain_id``."""
    foreign = foreign_msbs_nodes(names)
    if foreign:
        raise DomainInUseError(
            f'ROS domain {domain_id} already has msbs nodes: {", ".join(foreign)}. '
            'A run there would drive that graph: stop those nodes, or name another '
            'domain (--domain-id N or MSBS_ROS_DOMAIN_ID=N), or name none to let the '
            'run choose a free private one')


def _probe(domain_id: int, wait: float) -> List[str]:
    import rclpy
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain_id)
    try:
        # no /rosout publisher: the probes of a block share one process and one logger name
        node = rclpy.create_node('msbs_domain_probe', context=context,
                                 start_parameter_services=False, enable_rosout=False)
        try:
            return graph_nodes(node, wait=wait)
        finally:
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)


def _probe_all(domains: Iterable[int], wait: float) -> List[List[str]]:
    """Listen to every domain of ``domains`` at the same time; return their nodes in order."""
    domains = list(domains)
    if len(domains) <= 1:
        return [_probe(domain, wait) for domain in domains]
    with ThreadPoolExecutor(max_workers=len(domains)) as pool:
        return list(pool.map(lambda domain: _probe(domain, wait), domains))


def requested_domain(explicit: Optional[int] = None) -> Optional[int]:
    """Return the domain the user named: ``explicit``, else ``MSBS_ROS_DOMAIN_ID``, else None."""
    if explicit is not None:
        return int(explicit)
    value = os.environ.get('MSBS_ROS_DOMAIN_ID', '').strip()
    return int(value) if value else None


def choose_domain(requested: Optional[int] = None, *, wait: float = DISCOVERY_WAIT,
                  candidates: Iterable[int] = PRIVATE_DOMAINS) -> int:
    """
    Return the ROS domain for a run: ``requested`` if it holds no msbs node, else a free one.

    Parameters
    ----------
    requested : int, optional
        The domain the user named (:func:`requested_domain`); None: choose a private one.
    wait : float
        How long to listen for nodes in a domain [s].
    candidates : iterable of int
        Domains to choose from, tried from one derived from the process id on.

    Raises
    ------
    DomainInUseError
        ``requested`` holds msbs nodes (named in the message), or every candidate has nodes.

    """
    if requested is not None:
        refuse_msbs_nodes(int(requested), _probe(int(requested), wait))
        return int(requested)
    pool = list(candidates)
    start = os.getpid() % len(pool)
    busy = []
    for offset in range(len(pool)):
        domain = pool[(start + offset) % len(pool)]
        nodes = _probe(domain, wait)
        if not nodes:
            return domain
        busy.append(f'{domain} ({", ".join(nodes[:3])})')
    raise DomainInUseError('no free private ROS domain: ' + '; '.join(busy))


def choose_domain_block(size: int, requested: Optional[int] = None, *,
                        wait: float = DISCOVERY_WAIT) -> int:
    """
    Return the first of ``size`` consecutive domains for a run of several graphs (benchmarks).

    ``requested`` (the first domain the user named): each of its ``size`` domains is checked
    for msbs nodes as by :func:`choose_domain`. Otherwise the first block of
    :data:`PRIVATE_DOMAINS`, from one derived from the process id on, whose domains hold no
    node at all. The domains of a block are listened to at the same time (``wait`` seconds
    per block, not per domain).

    Raises
    ------
    DomainInUseError
        A named domain holds msbs nodes, or no block of free private domains exists.

    """
    if requested is not None:
        block = range(int(requested), int(requested) + size)
        for domain, nodes in zip(block, _probe_all(block, wait)):
            refuse_msbs_nodes(domain, nodes)
        return int(requested)
    starts = list(PRIVATE_DOMAINS)[:len(PRIVATE_DOMAINS) - size + 1]
    if not starts:
        raise DomainInUseError(f'a block of {size} domains does not fit in {PRIVATE_DOMAINS}')
    first = os.getpid() % len(starts)
    for offset in range(len(starts)):
        base = starts[(first + offset) % len(starts)]
        if not any(_probe_all(range(base, base + size), wait)):
            return base
    raise DomainInUseError(f'no block of {size} free private ROS domains')
