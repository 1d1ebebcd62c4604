"""``railstep log`` (info, recover, export, plot) and ``railstep replay`` over MCAP recordings.

Pure cores (``info``, ``recover``, ``export``, ``plot``, ``replay_core``) and thin command shells
(``log_cmd``, ``replay_cmd``). Bad input is a ``LogToolError`` or ``RecordingError``: one line
on stderr and exit status 2, never a traceback.
"""
