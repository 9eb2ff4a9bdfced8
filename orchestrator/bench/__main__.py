"""``python -m orchestrator.bench [--quick] [--out DIR] ...``: the same as ``rendezvous bench``."""

import sys

from orchestrator.cli import main

if __name__ == "__main__":
    sys.exit(main(["bench", *sys.argv[1:]]))
