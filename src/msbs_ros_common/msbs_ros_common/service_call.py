"""
Call a ROS 2 service and resend the request when its response does not come back.

``Client.wait_for_service`` returns once the server's request reader is discovered. The server
may not yet have discovered the client's response reader: Fast DDS then waits a short while for
it and drops the response (ros2/rmw_fastrtps#390). On a loaded machine that happens to the first
call of a freshly started node. A client that waits for one answer then waits forever, so
:func:`call_with_resend` sends the request again after an attempt timeout that doubles each time.
Use it for idempotent requests only (getting parameters, setting parameters to given values).
"""

from __future__ import annotations

import time
from typing import Optional

__all__ = ['call_with_resend']


def call_with_resend(client, request, *, timeout: float, first_attempt: float = 1.0,
                     poll: float = 0.001) -> Optional[object]:
    """
    Send ``request`` through ``client``; return the response, or None after ``timeout`` [s].

    The caller's executor must spin the client's node in another thread (the future is completed
    there). An attempt that gets no answer within its time (``first_attempt`` [s], doubled after
    each attempt) is withdrawn (``remove_pending_request``) and the request is sent again, so a
    response lost by the middleware costs one attempt, not the whole ``timeout``.
    """
    deadline = time.monotonic() + timeout
    attempt = first_attempt
    while True:
        future = client.call_async(request)
        attempt_end = min(deadline, time.monotonic() + attempt)
        while not future.done() and time.monotonic() < attempt_end:
            time.sleep(poll)
        if future.done():
            return future.result()
        client.remove_pending_request(future)
        if time.monotonic() >= deadline:
            return None
        attempt *= 2.0
