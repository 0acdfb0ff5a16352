"""Moved to mo2mo_ros.operator (issue 32): the old package path, its modules shims of the
operator room's (each the same module, but profiles: see there), until the last importer moves."""
