"""`mo2mo check-driver`: the driver conformance check (tools/check_driver.py, its own --help)."""
from __future__ import annotations

from mo2mo_ros.cli.registry import Verb
from mo2mo_ros.cli.verbs.tools import tool

VERB = Verb('check-driver', "check a robot driver against docs/driver_contract.md: it moves the "
            'robot (its --help)', 'mo2mo check-driver --role follower', tool('check_driver'),
            rank=25, passthrough=True)
