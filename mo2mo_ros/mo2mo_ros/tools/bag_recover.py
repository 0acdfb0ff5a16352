"""bag_recover: make a bag readable again after its recorder was killed (SIGKILL, power loss).

    bag_recover <bag folder> [<bag folder> ...]

Rebuilds every MCAP file of the folder that has no valid summary (or whose leading magic was
overwritten) from the records it holds up to its torn tail, and rebuilds metadata.yaml from the
files' contents (custom_data kept from the metadata.yaml the recorder wrote at start). Loses no
byte: every file it replaces is kept beside it as <name>.orig. A complete bag is left as it is.
Refused, every file left as it was and no temporary file behind: a .mcap file that is not MCAP,
a bag from which 0 messages can be recovered, a failure (a full disk); the error says what to
do. Exit status 0 when every bag was recovered, 1 otherwise. `--ros-args ...` is ignored, so
`ros2 run` works.
"""
from __future__ import annotations

import argparse
import sys

from mo2mo_ros.bags import BagError, recover_bag


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if '--ros-args' in argv:
        argv = argv[:argv.index('--ros-args')]
    parser = argparse.ArgumentParser(prog='bag_recover', description=__doc__.split('\n\n')[0])
    parser.add_argument('bags', nargs='+', help='rosbag2 bag folder(s)')
    options = parser.parse_args(argv)
    status = 0
    for bag in options.bags:
        try:
            print(recover_bag(bag))
        except (BagError, OSError) as err:
            print(f'bag_recover: {bag}: {err}', file=sys.stderr)
            status = 1
        except Exception as err:  # noqa: BLE001 - a damaged file can fail in any way: say so, go on
            print(f'bag_recover: {bag}: cannot recover ({type(err).__name__}: {err})',
                  file=sys.stderr)
            status = 1
    return status


if __name__ == '__main__':
    sys.exit(main())
