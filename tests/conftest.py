"""The test session's environment: no bus credentials unless a test makes its own.

Services find the passwords `railstep up` wrote in the state directory (``$RAILSTEP_STATE_DIR``
or ``~/.local/state/railstep``), and a client presenting one is refused by an open router,
which most tests start. So the whole session points ``$RAILSTEP_STATE_DIR`` below a plain
file: nothing is found there and nothing can be written there (not even by root), so a test
that runs ``railstep up`` must say ``--state-dir`` (its own tmp dir) or ``--insecure``.
"""

import os
import tempfile
from pathlib import Path

from services.common.zenoh_config import STATE_DIR_ENV, ZENOH_CONFIG_ENV


def pytest_configure(config) -> None:
    """Point ``$RAILSTEP_STATE_DIR`` below a plain file and drop ``$ZENOH_CONFIG``."""
    blocker = Path(tempfile.mkdtemp(prefix="railstep-test-state-")) / "not-a-directory"
    blocker.write_text("tests give railstep up --state-dir or --insecure\n")
    os.environ[STATE_DIR_ENV] = str(blocker / "railstep")
    os.environ.pop(ZENOH_CONFIG_ENV, None)
