"""Moved to mo2mo_ros.robots.urdf, its command line to mo2mo_ros.tools.generate_urdf (issue 32):
the names importers of this old path use (an installed generate_urdf made before the move runs
mo2mo_ros.core.urdf:main), re-exported until the last of them moves."""
from mo2mo_ros.robots.urdf import (BASE_LINK, TOOL_FRAME, VELOCITY_LIMIT,  # noqa: F401
                                   generate_urdf, link_names, prefixed, quat_to_rpy)
from mo2mo_ros.tools.generate_urdf import main  # noqa: F401
