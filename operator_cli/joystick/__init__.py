"""The joystick operator (`railstep operator --joystick /dev/input/jsN`).

events.py decodes the Linux joystick interface's ``js_event`` records; mapping.py turns
axes and buttons into a body-frame stick and stops (both pure); shell.py reads the device
and publishes on the bus with the operator's heartbeat.
"""
