"""
Default ROS 2 environment of every process the project starts (no rclpy import).

Fast DDS multicasts discovery on the machine's network unless told otherwise, so each msbs
process confines discovery to this host (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``) and picks
a domain id (``ROS_DOMAIN_ID``; default ``MSBS_ROS_DOMAIN_ID``, else 42) unless the caller's
environment already sets them. To open the graph to other machines, export
``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET`` and the same ``ROS_DOMAIN_ID`` everywhere.

Unless the environment names a Fast DDS profile file already (``FASTRTPS_DEFAULT_PROFILES_FILE``
or ``FASTDDS_DEFAULT_PROFILES_FILE``), the project's own (:func:`fastdds_profile_path`) is used:
a participant lease of 5 s instead of 20 s, so the readers of a killed node are dropped sooner
(docs/reliability.md, finding R4). Other RMW implementations ignore it.
"""

import importlib.resources
import os
from pathlib import Path
from typing import MutableMapping, Optional

__all__ = ['DEFAULT_DISCOVERY_RANGE', 'DEFAULT_DOMAIN_ID', 'FASTDDS_PROFILE_VARIABLES',
           'LOOP_DEPTH', 'PUBLISHER_DEPTH', 'apply_ros_defaults', 'fastdds_profile_path']

DEFAULT_DISCOVERY_RANGE = 'LOCALHOST'
DEFAULT_DOMAIN_ID = 42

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
    """Return the path of the package data file ``msbs_core/config/fastdds_profile.xml``."""
    return Path(str(importlib.resources.files('msbs_core') / 'config' / 'fastdds_profile.xml'))


def apply_ros_defaults(env: Optional[MutableMapping[str, str]] = None,
                       domain_id: Optional[int] = None) -> MutableMapping[str, str]:
    """
    Set the project's ROS 2 defaults in ``env`` (``os.environ`` by default) and return it.

    Parameters
    ----------
    env : mutable mapping, optional
        Environment to complete; values the caller set are kept.
    domain_id : int, optional
        Domain id to force (overrides the environment's).

    """
    env = os.environ if env is None else env
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', DEFAULT_DISCOVERY_RANGE)
    if not any(env.get(name) for name in FASTDDS_PROFILE_VARIABLES):
        env[FASTDDS_PROFILE_VARIABLES[0]] = str(fastdds_profile_path())
    if domain_id is not None:
        env['ROS_DOMAIN_ID'] = str(int(domain_id))
    else:
        env.setdefault('ROS_DOMAIN_ID', env.get('MSBS_ROS_DOMAIN_ID', str(DEFAULT_DOMAIN_ID)))
    return env
