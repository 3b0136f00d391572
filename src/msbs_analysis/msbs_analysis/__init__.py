"""
Offline analysis of recorded msbs bags.

metrics per strategy segment, balance estimate, report with plots.
"""
