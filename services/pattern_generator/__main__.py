"""`python -m services.pattern_generator`: the pattern generator service."""

import sys

from services.common.cli import command_parser
from services.pattern_generator.service import add_arguments, run

parser = command_parser("railstep pattern-generator", __doc__)
add_arguments(parser)
sys.exit(run(parser.parse_args()))
