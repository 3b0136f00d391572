"""
Suspension controller node.

pid, feedback_decoupling and geometric strategies, switchable live.
"""
