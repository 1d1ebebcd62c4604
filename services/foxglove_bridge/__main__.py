"""``python -m services.foxglove_bridge``: the bridge without the ``railstep`` entry point."""

import sys

from services.foxglove_bridge.service import main

sys.exit(main())
