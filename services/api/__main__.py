"""`python -m services.api`: the api process without the railstep CLI."""

import sys

from services.api.service import DESCRIPTION, add_arguments, run
from services.common.cli import run_standalone


def main(argv: list[str] | None = None) -> int:
    """Parse ``argv`` (default: the command line) and run the api; its exit status."""
    return run_standalone("python -m services.api", DESCRIPTION, add_arguments, run, argv)


if __name__ == "__main__":
    sys.exit(main())
