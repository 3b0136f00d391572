"""
Control laws of the vertical suspension (no ROS).

One module per concept: :mod:`.gains` (gain value objects and their defaults), :mod:`.pid`
(the filtered PID of Eq. 38/39), :mod:`.current_loop` (the inner PI current loop),
:mod:`.feedback_decoupling` (Eq. 23-29), :mod:`.geometric` (Eq. 30-37), :mod:`.estimator`
(steady-state Kalman filter) and :mod:`.controller` (the facade with strategy switching).
Design decisions: ``docs/control.md``.
"""

STRATEGIES = ('pid', 'feedback_decoupling', 'geometric')

__all__ = ['STRATEGIES']
