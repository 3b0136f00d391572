"""
Nonlinear vertical MSBS plant node.

integrates the physics core, publishes truth, measurements and /clock.
"""
