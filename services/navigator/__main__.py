"""`python -m services.navigator`: the navigator service."""

import argparse
import sys

from services.navigator.service import add_arguments, run

parser = argparse.ArgumentParser(prog="railstep navigator", description=__doc__)
add_arguments(parser)
sys.exit(run(parser.parse_args()))
