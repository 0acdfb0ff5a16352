"""mo2mo write: the operator writes one character with the leader (bilateral mode), as the
demo records a trial; with --record the recorder takes it into a labelled bag.

Ctrl-C (or SIGTERM) cancels the writing and waits, saying so, for the robots to come to rest;
a bag of a writing that did not end is labelled cut short (complete: false), so that no reader
takes it for a trial; exit 130. A refusal of the controller (an e-stop latched) or the operator
is one line with its reason, exit 1: the skill and the character are checked here first (what is
allowed said), a goal the operator refuses anyway is said with the reason it logged (/rosout),
and its --record bag is removed (a retry under the same name is not refused: the bag exists)."""
from __future__ import annotations

import time

import argparse

from mo2mo_ros.cli.registry import CliError, Verb
from mo2mo_ros.core.names import EXPERT, WRITERS, profile_key


def skill_name(text: str) -> str:
    """An argparse type: a profile the operator writes (core.names.WRITERS), as its bag label
    ('non_expert' -> 'non-expert'); anything else refused naming what is allowed."""
    for skill in WRITERS:
        if profile_key(text) == profile_key(skill):
            return skill
    raise argparse.ArgumentTypeError(
        f'unknown skill {text!r}: give {", ".join(WRITERS)} (non_expert is non-expert too)')


def add_arguments(parser) -> None:
    parser.add_argument('character', metavar='CHAR',
                        help="a key of characters.yaml ('ei'), a glyph ('永', '心') or a KanjiVG "
                             "key ('u5fc3')")
    parser.add_argument('--skill', default=EXPERT, type=skill_name,
                        help='expert | non-expert (or non_expert) | ideal-expert (the expert '
                             'with every random skill term off: the ceiling reference) '
                             '(default: %(default)s)')
    parser.add_argument('--seed', type=int, help="the trial's seed (same seed, same motion; "
                        'default: the trial number, + 100 for a non-expert)')
    parser.add_argument('--trial', type=int, default=1, help='trial number label (default: %(default)s)')
    parser.add_argument('--record', action='store_true', help='record it into a labelled bag')
    parser.add_argument('--bag', metavar='NAME',
                        help='bag folder name under the recorder\'s output_dir (with --record; '
                             'default: <skill>_<char>_<trial>_<date>-<time>)')


def character_key(name: str, characters_file: str = '') -> str:
    """The bag-name-safe key of a character ('永' -> 'ei') as the operator finds it (its
    characters_file, '' the package's, then KanjiVG); CliError saying why and what to look at
    where it knows none (find_character's KeyError; a KanjiVG entry it cannot plan)."""
    from mo2mo_ros.characters import find_character, load_characters
    from mo2mo_ros.tools.characters import key
    try:
        characters = load_characters(characters_file or None)
        return key(find_character(name, characters))
    except (KeyError, ValueError) as error:
        why = error.args[0] if error.args else error
        raise CliError(f'cannot write {name!r}: {why} (`mo2mo characters` lists them)') from None


def operator_characters_file(args, client) -> str | None:
    """The operator's characters_file parameter ('' the package's), None if it did not answer
    (within a few seconds) or names a file this machine cannot read: then the operator decides."""
    from pathlib import Path

    from rcl_interfaces.srv import GetParameters

    from mo2mo_ros.cli.ros import resolve
    service = client.create_client(GetParameters, f'{resolve(args, "operator")}/get_parameters')
    try:
        if not service.wait_for_service(timeout_sec=min(args.timeout, 5.0)):
            return None
        answer = client.call(service, GetParameters.Request(names=['characters_file']),
                             timeout=min(args.timeout, 5.0))
    except (RuntimeError, TimeoutError):
        return None
    finally:
        client.destroy_client(service)
    if len(answer.values) != 1:
        return None
    path = answer.values[0].string_value
    return path if path == '' or Path(path).expanduser().is_file() else None


def run(args) -> int:
    from mo2mo_ros.cli.reasons import Reasons
    from mo2mo_ros.cli.ros import session, wait_for, wait_status
    from mo2mo_ros.client.console import GoalRefused, Trial, set_bilateral, write_trial
    if args.bag and not args.record:
        raise CliError('--bag names the bag of --record: add --record')
    try:   # what this machine knows first: a typo costs no discovery
        character = character_key(args.character)
        known_here = True
    except CliError:
        character, known_here = args.character, False
    with session(args, 'write') as client:
        reasons = Reasons(client, args.ns)   # before any goal: the operator's logged refusal
        wait_status(args, client)
        if not known_here:   # the operator's characters_file may hold it; else refused here
            characters_file = operator_characters_file(args, client)
            if characters_file is not None:
                character = character_key(args.character, characters_file)
        try:
            trial = Trial(args.skill, args.trial, character,
                          **({} if args.seed is None else {'seed': args.seed}))
        except ValueError as error:
            raise CliError(str(error)) from None
        bag = None
        if args.record:
            bag = args.bag or f'{trial.bag_name}_{time.strftime("%Y%m%d-%H%M%S")}'
        servers = [client.set_mode, client.write]
        if args.record:
            servers += [client.start_recording, client.stop_recording, client.abandon_recording]
        wait_for(args, client, *servers)
        try:
            set_bilateral(client)
            result, started, stopped = write_trial(
                client, trial, f'{args.character} ({args.skill}, seed {trial.seed})', bag,
                say=print)
        except GoalRefused as error:    # the operator's reason is in its log, not the answer
            why = reasons.reason('operator', 'write refused:')
            raise CliError(f'write of {args.character!r} refused: {why}' if why
                           else f'{error} (its reason: the operator\'s log, mo2mo up\'s '
                           'output)') from None
        except RuntimeError as error:   # the controller's or the operator's refusal, a stall
            raise CliError((str(error).strip().splitlines() or [type(error).__name__])[0]) \
                from None
    if started is not None:
        print(f'bag: {stopped.bag_path or started.bag_path}')
    return 0


VERB = Verb('write', 'the operator writes a character (bilateral mode); --record: into a bag',
            'mo2mo write 永 --skill expert --seed 1 --record', run, add_arguments, rank=2)
