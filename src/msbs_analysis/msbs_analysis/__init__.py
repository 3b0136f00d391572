"""
Offline analysis of recorded msbs bags (ROS-free: rosbags, numpy, matplotlib).

Modules: ``run`` (load_run -> Run), ``segments`` (strategy segments), ``metrics`` and
``spectrum`` (signal metrics), ``evaluate`` (metric rows per segment), ``balance``
(aerodynamic loads from currents and positions), ``claims`` (paper claims as data),
``plots`` and ``report`` (Markdown report with figures), ``cli`` (``msbs_analyse``).
Definitions: docs/analysis.md.

"""
