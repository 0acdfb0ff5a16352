"""Moved to mo2mo_ros.evaluation.dtw (issue 32): this old path is the same module, kept until its
last importer (nodes/translator.py) moves."""
import sys

from mo2mo_ros.evaluation import dtw as _moved

sys.modules[__name__] = _moved
