"""
Default ROS 2 environment of every process the project starts (no rclpy import).

Fast DDS multicasts discovery on the machine's network unless told otherwise, so each msbs
process confines discovery to this host (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``) unless the
caller's environment sets a range. The domain is the caller's: ``ROS_DOMAIN_ID`` as exported,
0 when unset, as for any ROS 2 node (a plain ROS shell sees the nodes). Runs that the project
starts by itself (scenario runner, ``make demo``, benchmarks) pick a private domain instead
(:mod:`msbs_bringup.domain`). To open the graph to other machines, export
``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET`` and the same ``ROS_DOMAIN_ID`` everywhere.

Unless the environment names a Fast DDS profile file already (``FASTRTPS_DEFAULT_PROFILES_FILE``
or ``FASTDDS_DEFAULT_PROFILES_FILE``), the project's own (:func:`fastdds_profile_path`) is used:
a participant lease of 5 s instead of 20 s, so the readers of a killed node are dropped sooner
(docs/reliability.md, finding R4), and a writer heartbeat every 100 ms instead of 3 s, so a
reliable reader acknowledges (and has re-sent what it missed) within 0.1 s of a writer going
quiet, and a node stopped at a lockstep pause flushes its publishers at once. Other RMW
implementations ignore it.
"""

import importlib.resources
import os
from pathlib import Path
from typing import Mapping, MutableMapping, Optional

__all__ = ['DEFAULT_DISCOVERY_RANGE', 'ROS_DEFAULT_DOMAIN_ID', 'FASTDDS_PROFILE_VARIABLES',
           'LOOP_DEPTH', 'PUBLISHER_DEPTH', 'apply_ros_defaults', 'describe_ros_environment',
           'fastdds_profile_path']

DEFAULT_DISCOVERY_RANGE = 'LOCALHOST'
#: The domain of a ROS 2 process whose environment sets no ``ROS_DOMAIN_ID``.
ROS_DEFAULT_DOMAIN_ID = 0

#: History depth of the graph's publishers (reliable, transient local): a reader that matches
#: late (the recorder, when a node restarts at a segment boundary) or falls behind under load
#: still receives every message of the last PUBLISHER_DEPTH steps, so nothing is lost.
PUBLISHER_DEPTH = 10000
#: History depth of the loop's subscriptions (reliable, volatile): lockstep has at most a few
#: messages in flight.
LOOP_DEPTH = 1

#: Environment variables naming a Fast DDS XML profile file (Fast DDS 2.x reads the first).
FASTDDS_PROFILE_VARIABLES = ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE')


def fastdds_profile_path() -> Path:
    """Return the path of the package data file ``msbs_ros_common/config/fastdds_profile.xml``."""
    package = importlib.resources.files('msbs_ros_common')
    return Path(str(package / 'config' / 'fastdds_profile.xml'))


def apply_ros_defaults(env: Optional[MutableMapping[str, str]] = None,
                       domain_id: Optional[int] = None) -> MutableMapping[str, str]:
    """
    Set the project's ROS 2 defaults in ``env`` (``os.environ`` by default) and return it.

    Discovery is confined to this host and the project's Fast DDS profile is named unless the
    caller set them. ``ROS_DOMAIN_ID`` is left as the caller has it (unset means domain 0).

    Parameters
    ----------
    env : mutable mapping, optional
        Environment to complete; values the caller set are kept.
    domain_id : int, optional
        Domain id to set (overrides the environment's).

    """
    env = os.environ if env is None else env
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', DEFAULT_DISCOVERY_RANGE)
    if not any(env.get(name) for name in FASTDDS_PROFILE_VARIABLES):
        env[FASTDDS_PROFILE_VARIABLES[0]] = str(fastdds_profile_path())
    if domain_id is not None:
        env['ROS_DOMAIN_ID'] = str(int(domain_id))
    return env


def describe_ros_environment(env: Optional[Mapping[str, str]] = None) -> str:
    """
    Return the one start-up line naming the domain and discovery range of ``env``.

    E.g. ``ROS domain 0 (ROS_DOMAIN_ID unset), discovery LOCALHOST (this host only; export
    ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET to open it to the network)``.
    """
    env = os.environ if env is None else env
    domain = (env.get('ROS_DOMAIN_ID') or '').strip()
    where = f'ROS domain {domain} (ROS_DOMAIN_ID)' if domain else \
        f'ROS domain {ROS_DEFAULT_DOMAIN_ID} (ROS_DOMAIN_ID unset)'
    discovery = env.get('ROS_AUTOMATIC_DISCOVERY_RANGE', DEFAULT_DISCOVERY_RANGE)
    note = {'LOCALHOST': 'this host only; export ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET to open '
                         'it to the network'}.get(discovery.upper(), 'set by the environment')
    return f'{where}, discovery {discovery} ({note})'
