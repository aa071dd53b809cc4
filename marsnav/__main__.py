"""``python -m marsnav``: the ``marsnav`` command, for an environment without its script."""

import sys

from marsnav.cli import main

if __name__ == "__main__":
    sys.exit(main())
