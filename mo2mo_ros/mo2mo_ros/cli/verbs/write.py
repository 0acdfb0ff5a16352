"""mo2mo write: the operator writes one character with the leader (bilateral mode), as the
demo records a trial; with --record the recorder takes it into a labelled bag.

Ctrl-C (or SIGTERM) cancels the writing and waits, saying so, for the robots to come to rest;
a bag of a writing that did not end is labelled cut short (complete: false), so that no reader
takes it for a trial; exit 130. A refusal of the controller (an e-stop latched) or the operator
is one line, exit 1."""
from __future__ import annotations

import time

from mo2mo_ros.cli.registry import CliError, Verb


def add_arguments(parser) -> None:
    parser.add_argument('character', metavar='CHAR',
                        help="a key of characters.yaml ('ei'), a glyph ('永', '心') or a KanjiVG "
                             "key ('u5fc3')")
    parser.add_argument('--skill', default='expert', help='expert | non-expert (default: %(default)s)')
    parser.add_argument('--seed', type=int, help="the trial's seed (same seed, same motion; "
                        'default: the trial number, + 100 for a non-expert)')
    parser.add_argument('--trial', type=int, default=1, help='trial number label (default: %(default)s)')
    parser.add_argument('--record', action='store_true', help='record it into a labelled bag')
    parser.add_argument('--bag', metavar='NAME',
                        help='bag folder name under the recorder\'s output_dir (with --record; '
                             'default: <skill>_<char>_<trial>_<date>-<time>)')


def character_key(name: str) -> str:
    """The bag-name-safe key of a character ('永' -> 'ei'); the name as given if this machine
    does not know it (the operator of the graph decides)."""
    from mo2mo_ros.core.operator_model.profiles import find_character
    from mo2mo_ros.tools.characters import key
    try:
        return key(find_character(name))
    except (KeyError, ValueError, OSError):
        return name


def run(args) -> int:
    from mo2mo_ros.cli.ros import session, wait_for, wait_status
    from mo2mo_ros.client.console import Trial, set_bilateral, write_trial
    if args.bag and not args.record:
        raise CliError('--bag names the bag of --record: add --record')
    character = character_key(args.character)
    try:
        trial = Trial(args.skill, args.trial, character,
                      **({} if args.seed is None else {'seed': args.seed}))
    except ValueError as error:
        raise CliError(str(error)) from None
    bag = None
    if args.record:
        bag = args.bag or f'{trial.bag_name}_{time.strftime("%Y%m%d-%H%M%S")}'
    with session(args, 'write') as client:
        wait_status(args, client)
        servers = [client.set_mode, client.write]
        if args.record:
            servers += [client.start_recording, client.stop_recording, client.abandon_recording]
        wait_for(args, client, *servers)
        try:
            set_bilateral(client)
            result, started, stopped = write_trial(
                client, trial, f'{args.character} ({args.skill}, seed {trial.seed})', bag,
                say=print)
        except RuntimeError as error:   # the controller's or the operator's refusal, a stall
            raise CliError((str(error).strip().splitlines() or [type(error).__name__])[0]) \
                from None
    if started is not None:
        print(f'bag: {stopped.bag_path or started.bag_path}')
    return 0


VERB = Verb('write', 'the operator writes a character (bilateral mode); --record: into a bag',
            'mo2mo write 永 --skill expert --seed 1 --record', run, add_arguments, rank=2)
