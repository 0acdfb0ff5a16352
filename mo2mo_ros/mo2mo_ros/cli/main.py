"""mo2mo: drive the motion-copying graph from the command line, over ROS only.

    mo2mo VERB [options] [--ros-args ...]        mo2mo VERB --help

Each verb is one module under mo2mo_ros/cli/verbs/ that defines VERB (or VERBS), a
registry.Verb; a new module there is a new verb, nothing else to change. The graph is found on
$ROS_DOMAIN_ID (as every ROS 2 tool finds it), in the namespace --ns.
"""
from __future__ import annotations

import argparse
import math
import sys

from mo2mo_ros.cli.registry import CliError, Verb, discover, split_ros_args

#: What a verb may raise for what the user can fix: said in one line, exit 1, no traceback.
USER_ERRORS = (CliError, TimeoutError, RuntimeError, ValueError, OSError)
#: [s] the longest --timeout taken: a day (a wait has to end)
MAX_TIMEOUT_S = 86_400.0


def seconds(text: str, most: float = MAX_TIMEOUT_S) -> float:
    """An argparse type: a wait in seconds, finite, > 0 and at most `most`. nan, inf, 0 and
    negative waits are refused (a NaN deadline never passes: the wait would last forever)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r} is not a number of seconds') from None
    if not (math.isfinite(value) and 0 < value <= most):
        raise argparse.ArgumentTypeError(
            f'{text} s is not a wait: give a number of seconds > 0 and at most {most:g}')
    return value


class OneLineParser(argparse.ArgumentParser):
    """argparse, whose usage errors are one line naming the fix (exit 2)."""

    def error(self, message):
        self.exit(2, f'{self.prog}: {message} (see {self.prog} --help)\n')


def build_parser(verbs: list[Verb]) -> argparse.ArgumentParser:
    epilog = 'verbs, each with an example:\n' + '\n'.join(
        f'  {v.name:<11} {v.summary}\n  {"":<11}   $ {v.example}' for v in verbs)
    parser = OneLineParser(prog='mo2mo', description=__doc__.split('\n\n')[0],
                           epilog=epilog, formatter_class=argparse.RawDescriptionHelpFormatter)
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument('--ns', default='/', metavar='NAMESPACE',
                        help="the graph's namespace (mo2mo up --ns; default: %(default)s)")
    common.add_argument('--timeout', type=seconds, default=20.0, metavar='S',
                        help='longest wait for a node, service or action server of the graph '
                             f'to be discovered, > 0 and at most {MAX_TIMEOUT_S:g} s '
                             '(default: %(default)s s)')
    common.add_argument('--no-daemon', action='store_true',
                        help='discover the graph in this process, not through the graph daemon, '
                             'and start none (mo2mo daemon; $MO2MO_NO_DAEMON=1: always)')
    subparsers = parser.add_subparsers(dest='verb', metavar='VERB', parser_class=OneLineParser,
                                       help='one of the verbs below; mo2mo VERB --help for its options')
    for verb in verbs:
        if verb.passthrough:
            subparsers.add_parser(verb.name, add_help=False)
            continue
        sub = subparsers.add_parser(
            verb.name, parents=[] if verb.offline else [common],
            description=verb.summary, epilog=f'example:\n  {verb.example}',
            formatter_class=argparse.RawDescriptionHelpFormatter)
        verb.add_arguments(sub)
        sub.set_defaults(verb_object=verb)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    verbs = discover()
    by_name = {v.name: v for v in verbs}
    # a tool's own command line as it is (it strips --ros-args itself): `mo2mo demo --help`
    if argv and argv[0] in by_name and by_name[argv[0]].passthrough:
        return _run(by_name[argv[0]], argv[0], lambda: by_name[argv[0]].run(argv[1:]))
    own, ros_args = split_ros_args(argv)
    parser = build_parser(verbs)
    args = parser.parse_args(own)
    if args.verb is None:
        parser.print_help()
        return 2
    args.ros_args = ros_args
    return _run(args.verb_object, args.verb, lambda: args.verb_object.run(args))


def _run(verb: Verb, name: str, body) -> int:
    try:
        code = body()
    except KeyboardInterrupt:
        print(f'mo2mo {name}: interrupted', file=sys.stderr)
        return 130
    except BrokenPipeError:           # `mo2mo topics | head`: the reader has what it wanted
        import os
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except USER_ERRORS as error:
        message = (str(error).strip().splitlines() or [type(error).__name__])[0]
        print(f'mo2mo {name}: {message}', file=sys.stderr)
        return 1
    return 0 if code is None else int(code)


if __name__ == '__main__':
    sys.exit(main())
