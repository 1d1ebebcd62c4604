"""The hook every command request (POST) goes through before it reaches the bus.

Bearer tokens and rate limiting are a later issue; they go here, as this dependency (or an
override of it: ``app.dependency_overrides[command_guard] = ...``), raising HTTPException
401/429. It accepts everything today.
"""

from fastapi import Request


def command_guard(request: Request) -> None:
    """Let ``request`` through (no authentication or rate limit yet)."""
    del request  # the future guard reads its headers and client address
