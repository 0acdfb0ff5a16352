"""mo2mo bag info|recover: a rosbag2 folder's metadata (topics, counts, duration, labels), read
here; recover: tools/bag_recover (a bag whose recorder was killed; the files it replaces are
kept as <name>.orig, a file that is not MCAP or a bag with nothing to recover is refused)."""
from __future__ import annotations

from pathlib import Path

from mo2mo_ros.cli.registry import CliError, Verb


def add_arguments(parser) -> None:
    parser.add_argument('action', choices=('info', 'recover'),
                        help='info: what the bag holds; recover: rebuild the torn MCAP files of '
                             'a killed recording (each original kept as <name>.orig)')
    parser.add_argument('bag', metavar='BAG', type=Path, help='rosbag2 folder')


def run(args) -> int:
    from mo2mo_ros.core.bag import BagError, read_labels, read_metadata, recover_bag
    if args.action == 'recover':   # as tools/bag_recover does, its errors in the CLI's one line
        try:
            print(recover_bag(args.bag))
        except (BagError, OSError) as error:
            raise CliError(f'{args.bag}: {error}') from None
        except Exception as error:  # noqa: BLE001 - a damaged file can fail in any way: say so
            raise CliError(f'{args.bag}: cannot recover ({type(error).__name__}: {error})') \
                from None
        return 0
    try:
        info = read_metadata(args.bag)
        labels = read_labels(args.bag)
    except (BagError, OSError) as error:
        raise CliError(f'{args.bag}: {error}') from None
    duration = info.get('duration', {}).get('nanoseconds', 0) * 1e-9
    start = info.get('starting_time', {}).get('nanoseconds_since_epoch', 0) * 1e-9
    print(f'bag:       {args.bag.resolve()}')
    print(f'storage:   {info.get("storage_identifier", "?")} (rosbag2 metadata v{info.get("version", "?")}), '
          f'files: {", ".join(str(p) for p in info.get("relative_file_paths", []))}')
    print(f'duration:  {duration:.3f} s, start {start:.3f} s')
    print(f'messages:  {info.get("message_count", 0)}')
    print('topics:')
    topics = info.get('topics_with_message_count', [])
    width = max((len(t['topic_metadata']['name']) for t in topics), default=0)
    for t in topics:
        meta = t['topic_metadata']
        print(f'  {meta["name"]:<{width}}  {t["message_count"]:>8}  {meta["type"]}')
    if labels:
        print('labels:    ' + ', '.join(f'{k}={v}' for k, v in labels.items()))
    return 0


VERB = Verb('bag', 'what a bag holds: topics, message counts, duration, labels (recover: mend one)',
            'mo2mo bag info output/graph/bags/expert_ei_1', run, add_arguments, rank=14,
            offline=True)
