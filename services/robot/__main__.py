"""`python -m services.robot`: the robot process without the railstep CLI."""

import sys

from services.common.cli import run_standalone
from services.robot.service import DESCRIPTION, add_arguments, run


def main(argv: list[str] | None = None) -> int:
    """Parse ``argv`` (default: the command line) and run the robot; its exit status."""
    return run_standalone("python -m services.robot", DESCRIPTION, add_arguments, run, argv)


if __name__ == "__main__":
    sys.exit(main())
