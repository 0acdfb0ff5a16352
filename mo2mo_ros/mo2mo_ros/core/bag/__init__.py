"""Moved to mo2mo_ros.bags (issue 32): the old package path; its modules are the bags room's
(each old module path is the same module), its names the seam's, until the last importer moves."""
from mo2mo_ros.bags import *  # noqa: F401,F403
from mo2mo_ros.bags import __all__  # noqa: F401
