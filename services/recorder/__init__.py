"""The recorder: every railstep/** message into crash-safe MCAP files, plus Foxglove channels.

``core`` is pure (what to write, given messages and the clock; when to rotate), ``foxglove``
turns railstep messages into Foxglove's well-known messages, ``service`` is the process shell.
"""
