"""mo2mo estop: the controller's ~/estop: zero force, idle, any replay ended, and latched:
write, replay and every mode change are refused until `mo2mo mode bilateral` (or idle) resumes."""
from __future__ import annotations

from mo2mo_ros.cli.registry import CliError, Verb


def run(args) -> int:
    from std_srvs.srv import Trigger

    from mo2mo_ros.cli.ros import session, wait_for
    with session(args, 'estop') as client:
        wait_for(args, client, client.estop)
        answer = client.call(client.estop, Trigger.Request())
    if not answer.success:
        raise CliError(f'e-stop refused: {answer.message}')
    print(answer.message)
    return 0


VERB = Verb('estop', 'emergency stop: zero force, idle, latched until `mo2mo mode bilateral` '
            'resumes', 'mo2mo estop', run, rank=6)
