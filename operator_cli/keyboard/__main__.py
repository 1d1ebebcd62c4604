"""``python -m operator_cli.keyboard``: the keyboard operator (as ``railstep operator``)."""

import sys

from operator_cli.keyboard.command import main

sys.exit(main())
