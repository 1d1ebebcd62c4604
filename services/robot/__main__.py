"""`python -m services.robot`: the robot process without the railstep CLI."""

import sys

from services.common.cli import command_parser
from services.robot.service import DESCRIPTION, add_arguments, run


def main(argv: list[str] | None = None) -> int:
    """Parse ``argv`` (default: the command line) and run the robot; its exit status."""
    parser = command_parser("python -m services.robot", DESCRIPTION)
    add_arguments(parser)
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
