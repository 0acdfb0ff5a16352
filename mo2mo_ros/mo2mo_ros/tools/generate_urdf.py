"""generate_urdf: write the brush robot's URDF, made from its MJCF (mo2mo_ros.robots.urdf).

    generate_urdf [--model brush_robot.xml] [--output urdf/brush_robot.urdf]
"""
from __future__ import annotations

import argparse
from pathlib import Path
import sys

from mo2mo_ros.robots.urdf import generate_urdf


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--model', help='MJCF file (default: the packaged brush_robot.xml)')
    parser.add_argument('--output', help='URDF file to write (default: stdout)')
    options = parser.parse_args(argv)
    text = generate_urdf(options.model)
    if options.output:
        Path(options.output).write_text(text)
    else:
        sys.stdout.write(text)


if __name__ == '__main__':
    main()
