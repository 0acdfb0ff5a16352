"""mo2mo translate: the translator's ~/translate of a recorded non-expert bag."""
from __future__ import annotations

from pathlib import Path

from mo2mo_ros.cli.registry import CliError, Verb

#: how the translator's answer begins when it has no model to translate with
NO_MODEL = 'no model:'


def add_arguments(parser) -> None:
    parser.add_argument('bag', metavar='BAG', type=Path, help='rosbag2 folder of the demonstration')
    parser.add_argument('--model', type=Path,
                        help='translator file: a GAN checkpoint (.safetensors) or an expert hand '
                             "(.json) from `mo2mo train [--translator expert_hand]` (default: the "
                             "translator's model parameter, empty unless `mo2mo up --model` set "
                             'it)')
    parser.add_argument('--output', metavar='NAME',
                        help="bag folder under the translator's output_dir (default: "
                             'translated_<BAG name>)')
    parser.add_argument('--call-timeout', type=float, default=300.0, metavar='S',
                        help='longest wait for the answer (default: %(default)s s)')


def run(args) -> int:
    from mo2mo_msgs.srv import Translate

    from mo2mo_ros.cli.ros import session, wait_for
    if not args.bag.exists():
        raise CliError(f'no bag {args.bag}: no such folder (give a rosbag2 folder, with its '
                       'metadata.yaml, of a non-expert demonstration)')
    if not (args.bag / 'metadata.yaml').is_file():
        raise CliError(f'{args.bag} is no rosbag2 folder (no metadata.yaml)')
    if args.model is not None and not args.model.is_file():
        raise CliError(f'no translator file {args.model} (--model)')
    request = Translate.Request(input_bag=str(args.bag.resolve()),
                                output_bag=args.output or f'translated_{args.bag.resolve().name}',
                                model=str(args.model.resolve()) if args.model else '')
    with session(args, 'translate') as client:
        wait_for(args, client, client.translate_client)
        answer = client.call(client.translate_client, request, timeout=args.call_timeout)
    if not answer.success:
        if answer.message.startswith(NO_MODEL) and args.model is None:
            # the node's words name its parameter; here the fix is this command's option
            raise CliError('translator: no model: give one with --model FILE (`mo2mo train` '
                           'writes it: a GAN checkpoint, or expert_hand.json with --translator '
                           'expert_hand), or start the graph with `mo2mo up --model FILE` (or: '
                           'mo2mo params set /translator model FILE)')
        raise CliError(f'translator: {answer.message}')
    print(answer.message)
    if answer.summary:
        print(f'  {"axis":<4} {"input min":>10} {"input max":>10} {"output min":>10} '
              f'{"output max":>10} {"DTW to input":>12}')
        for a in answer.summary:
            print(f'  {a.axis:<4} {a.input_min:>10.4g} {a.input_max:>10.4g} {a.output_min:>10.4g} '
                  f'{a.output_max:>10.4g} {a.dtw_to_input:>12.4g}')
    print(f'bag: {answer.output_bag} ({answer.num_samples} samples)')
    return 0


VERB = Verb('translate', 'translate a non-expert bag into an expert-like trajectory bag',
            'mo2mo translate output/graph/bags/non-expert_ei_1 --model '
            'output/demo/gan/checkpoint_last.safetensors', run, add_arguments, rank=4)
