"""What a person types: the railstep command, the keyboard and joystick operators, the log tools."""
