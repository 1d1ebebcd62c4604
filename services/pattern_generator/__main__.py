"""`python -m services.pattern_generator`: the pattern generator service."""

import argparse
import sys

from services.pattern_generator.service import add_arguments, run

parser = argparse.ArgumentParser(prog="railstep pattern-generator", description=__doc__)
add_arguments(parser)
sys.exit(run(parser.parse_args()))
