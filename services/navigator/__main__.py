"""`python -m services.navigator`: the navigator service."""

import sys

from services.common.cli import command_parser
from services.navigator.service import add_arguments, run

parser = command_parser("railstep navigator", __doc__)
add_arguments(parser)
sys.exit(run(parser.parse_args()))
