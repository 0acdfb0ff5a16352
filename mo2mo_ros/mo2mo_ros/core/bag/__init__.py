"""Moved to mo2mo_ros.bags (issue 32): the old package path, its names the seam's, its modules
codec and play the room's (each the same module), kept until its last importers move (cli/verbs,
nodes/translator.py, tools/transfer.py and their tests)."""
from mo2mo_ros.bags import *  # noqa: F401,F403
from mo2mo_ros.bags import __all__  # noqa: F401
