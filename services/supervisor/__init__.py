"""Starting, watching and restarting the stack's processes (`railstep up`)."""
