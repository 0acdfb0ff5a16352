"""The tools as verbs: `mo2mo demo ...` is `demo ...` (its own command line and --help)."""
from __future__ import annotations

import importlib
import sys

from mo2mo_ros.cli.registry import Verb


def tool(name: str):
    """run(argv) of mo2mo_ros.tools.<name>: its main(argv), under the name it was called by:
    its argparse takes its prog from sys.argv[0] (`usage: mo2mo train`, not `usage: train`)."""
    def run(argv):
        called = sys.argv[0]
        sys.argv[0] = f'mo2mo {name}'
        try:
            return importlib.import_module(f'mo2mo_ros.tools.{name}').main(argv)
        finally:
            sys.argv[0] = called
    return run


VERBS = (
    Verb('demo', 'the main job: record, train, translate, replay, report (its --help)',
         'mo2mo demo --output-dir output/demo', tool('demo'), rank=20, passthrough=True),
    Verb('train', 'train the translator on recorded bags (its --help)',
         'mo2mo train --bags output/demo/bags --output-dir output/gan --holdout 1', tool('train'),
         rank=21, passthrough=True),
    Verb('evaluate', "Table II of a model on held-out bags (its --help)",
         'mo2mo evaluate --model output/gan/checkpoint_last.safetensors --split output/gan/split.json',
         tool('evaluate'), rank=22, passthrough=True),
    Verb('transfer', 'the held-out characters protocol (its --help)',
         'mo2mo transfer --output-dir output/transfer', tool('transfer'), rank=23, passthrough=True),
    Verb('characters', 'the characters the operator writes (its --help)', 'mo2mo characters 心',
         tool('characters'), rank=24, passthrough=True),
)
