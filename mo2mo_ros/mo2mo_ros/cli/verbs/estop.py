"""mo2mo estop: the controller's ~/estop: zero force, idle, any replay ended, and latched:
write, replay and every mode change are refused until `mo2mo mode bilateral` (or idle) resumes.

The e-stop never depends on the graph daemon: it is asked only where one runs already and
answers at once (within DAEMON_ESTOP_S, the service matched); otherwise, and on any failure of
it, this process calls ~/estop itself (an e-stop sent twice is one e-stop: it latches). No
daemon is started by it."""
from __future__ import annotations

from mo2mo_ros.cli.registry import CliError, Verb

#: [s] the longest the e-stop waits on a daemon (its connection, the service's match and the
#: controller's answer) before calling ~/estop from this process
DAEMON_ESTOP_S = 1.0


def through_daemon(args, service: str):
    """The controller's answer through a daemon already up, or None (go direct)."""
    from std_srvs.srv import Trigger

    from mo2mo_ros.cli import daemon
    from mo2mo_ros.cli.ros import from_plain, srv_type_name
    if daemon.disabled(args):
        return None
    try:
        reply = daemon.request('call', DAEMON_ESTOP_S, service=service,
                               type=srv_type_name(Trigger), request={},
                               wait=DAEMON_ESTOP_S / 2, timeout=DAEMON_ESTOP_S / 2)
    except (daemon.DaemonUnavailable, daemon.DaemonLost, daemon.DaemonRefused):
        return None
    return from_plain(Trigger.Response, reply['response'])


def direct(args):
    from std_srvs.srv import Trigger

    from mo2mo_ros.cli.ros import session, wait_for
    with session(args, 'estop') as client:
        wait_for(args, client, client.estop)
        return client.call(client.estop, Trigger.Request())


def run(args) -> int:
    from mo2mo_ros.cli.ros import resolve
    answer = through_daemon(args, resolve(args, 'bilateral_controller/estop'))
    if answer is None:
        answer = direct(args)
    if not answer.success:
        raise CliError(f'e-stop refused: {answer.message}')
    print(answer.message)
    return 0


VERB = Verb('estop', 'emergency stop: zero force, idle, latched until `mo2mo mode bilateral` '
            'resumes', 'mo2mo estop', run, rank=6)
