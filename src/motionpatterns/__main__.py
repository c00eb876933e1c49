"""``python -m motionpatterns``: the ``motionpatterns`` command."""

import sys

from motionpatterns.cli import main

if __name__ == "__main__":
    sys.exit(main())
