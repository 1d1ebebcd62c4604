"""A zenoh router as a railstep process (a zenoh session in router mode: no zenohd binary)."""
