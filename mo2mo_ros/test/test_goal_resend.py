"""GraphWatch.send_goal survives a lost goal answer: it resends with the same goal id, and a
"rejected" resend is told from a refusal by the server's answer to a result request."""
import time

import pytest
from rclpy.action import ActionClient, ActionServer, GoalResponse

from mo2mo_msgs.action import WriteCharacter
from mo2mo_ros.testing import GraphWatch


class DropFirstGoalAnswers:
    """The action server's handle, with its first `count` goal answers lost on the way."""

    def __init__(self, handle, count: int = 1):
        self._inner, self.count = handle, count

    def send_goal_response(self, header, response):
        if self.count > 0:
            self.count -= 1
            return
        self._inner.send_goal_response(header, response)

    def __getattr__(self, name):
        return getattr(self._inner, name)

    def __enter__(self):
        return self._inner.__enter__()

    def __exit__(self, *exc):
        return self._inner.__exit__(*exc)


@pytest.mark.parametrize('duration', [0.1, 8.0])   # ends before the resend / still runs after it
@pytest.mark.parametrize('lost', [0, 1, 2])
def test_an_accepted_goal_whose_answer_is_lost_is_still_followed(ros, lost, duration):
    executed = []

    def execute(handle):
        executed.append(handle.request.character)
        time.sleep(duration)
        handle.succeed()
        return WriteCharacter.Result(success=True, message='written')
    server = ActionServer(ros.node('server'), WriteCharacter, 'write', execute)
    server._handle = DropFirstGoalAnswers(server._handle, lost)
    probe = ros.node('probe')
    client = ActionClient(probe, WriteCharacter, 'write')
    assert client.wait_for_server(timeout_sec=10)
    watch = GraphWatch(probe)
    handle = watch.send_goal(client, WriteCharacter.Goal(character='ei'), 30)
    assert handle.accepted
    result = watch.wait(handle.get_result_async(), 30, 'result').result
    assert (result.success, result.message) == (True, 'written')
    assert executed == ['ei']          # once, however many requests went out


@pytest.mark.parametrize('lost', [0, 1])
def test_a_refused_goal_is_refused_even_when_its_first_answer_is_lost(ros, lost):
    server = ActionServer(ros.node('server'), WriteCharacter, 'write', lambda h: None,
                          goal_callback=lambda goal: GoalResponse.REJECT)
    server._handle = DropFirstGoalAnswers(server._handle, lost)
    probe = ros.node('probe')
    client = ActionClient(probe, WriteCharacter, 'write')
    assert client.wait_for_server(timeout_sec=10)
    handle = GraphWatch(probe).send_goal(client, WriteCharacter.Goal(character='ei'), 30)
    assert not handle.accepted


def test_no_answer_at_all_times_out_naming_the_requests(ros):
    server = ActionServer(ros.node('server'), WriteCharacter, 'write', lambda h: None)
    server._handle = DropFirstGoalAnswers(server._handle, 100)
    probe = ros.node('probe')
    client = ActionClient(probe, WriteCharacter, 'write')
    assert client.wait_for_server(timeout_sec=10)
    with pytest.raises(TimeoutError, match=r'no goal response after 7 s \(3 requests\)'):
        GraphWatch(probe).send_goal(client, WriteCharacter.Goal(character='ei'), 7)
