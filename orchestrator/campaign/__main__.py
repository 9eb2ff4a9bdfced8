"""``python -m orchestrator.campaign``: the ``rendezvous montecarlo`` command on its own."""

import sys

from orchestrator.campaign.cli import _cli_main

sys.exit(_cli_main())
