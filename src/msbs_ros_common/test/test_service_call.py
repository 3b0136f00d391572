"""call_with_resend: a lost response costs one attempt; a dead server returns None in time."""

import time

from msbs_ros_common.service_call import call_with_resend


class _Future:
    def __init__(self, result=None):
        self._result = result

    def done(self):
        return self._result is not None

    def result(self):
        return self._result


class _Client:
    """A client whose server answers only the requests numbered in ``answered`` (0-based)."""

    def __init__(self, answered):
        self.answered = set(answered)
        self.sent = []
        self.withdrawn = []

    def call_async(self, request):
        number = len(self.sent)
        self.sent.append(request)
        return _Future(('response', request, number) if number in self.answered else None)

    def remove_pending_request(self, future):
        self.withdrawn.append(future)


def test_a_lost_response_is_recovered_by_sending_the_request_again():
    client = _Client(answered={1})
    response = call_with_resend(client, 'get', timeout=5.0, first_attempt=0.05)
    assert response == ('response', 'get', 1)
    assert client.sent == ['get', 'get']
    assert len(client.withdrawn) == 1


def test_an_answer_to_the_first_request_sends_it_once():
    client = _Client(answered={0})
    assert call_with_resend(client, 'get', timeout=5.0) == ('response', 'get', 0)
    assert client.sent == ['get'] and client.withdrawn == []


def test_a_server_that_never_answers_gives_none_after_the_timeout_with_doubling_attempts():
    client = _Client(answered=())
    start = time.monotonic()
    assert call_with_resend(client, 'get', timeout=0.35, first_attempt=0.05) is None
    elapsed = time.monotonic() - start
    assert 0.35 <= elapsed < 1.0
    # attempts of 0.05, 0.1, 0.2 (cut at the deadline): three sends, each withdrawn
    assert len(client.sent) == 3
    assert len(client.withdrawn) == 3
