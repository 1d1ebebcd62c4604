"""``python -m services.recorder``: the recorder without the ``railstep`` entry point."""

import sys

from services.recorder.service import main

sys.exit(main())
