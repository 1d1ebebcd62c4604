"""Plumbing every railstep process shares: the bus (Zenoh), its configuration, MCAP logging."""
