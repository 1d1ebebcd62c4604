"""The keyboard operator (`railstep operator`): a pure core and a thin terminal shell.

core.py maps keys to targets and draws the status text (no I/O, no clock); terminal.py puts
the terminal in keyboard mode and paints it; shell.py wires both to the bus with the
heartbeat; command.py is the CLI entry point (``add_arguments``, ``run``).
"""
