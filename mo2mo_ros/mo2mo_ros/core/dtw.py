"""Moved to mo2mo_ros.evaluation.dtw (issue 32): this old path is the same module until its last
importer moves."""
import sys

from mo2mo_ros.evaluation import dtw as _moved

sys.modules[__name__] = _moved
