"""The keyboard operator (`railstep operator`): pure modules and a thin terminal shell.

decoding.py turns terminal bytes into key tokens; services/common/key_bindings.py says what
the goal-nudging keys do; core.py holds the operator's state and its reaction to keys and to
the bus; screen.py renders the status text; terminal.py paints it in keyboard mode (raw mode
from operator_cli/raw_terminal.py, shared with replay); shell.py wires them to the bus with the
heartbeat; command.py is the CLI entry point (``add_arguments``, ``run``).
"""
