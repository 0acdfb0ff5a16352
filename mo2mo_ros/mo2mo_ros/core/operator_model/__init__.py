"""Moved to mo2mo_ros.operator (issue 32): the old package path, its modules planner (the
operator room's, the same module) and profiles (see there), kept until their last importers move
(cli/verbs/write.py, tools/transfer.py, bench_transfer.py, test_transfer.py)."""
