"""The api's bearer token: where it comes from, when it is required, how it is checked.

The token comes from ``$RAILSTEP_API_TOKEN`` or a file (``--token-file``, first line; the file
wins when both are set, since it is the explicit choice). It is required whenever the api
listens on anything but loopback, and on loopback with ``--require-token``; a token that is
configured is always enforced, so setting one never silently leaves the api open.

The token is compared with ``hmac.compare_digest`` (constant time) and is never logged: it
lives only in ``ApiSettings.api_token`` (excluded from its repr) and in ``BearerToken``, whose
repr hides it too.
"""

import hashlib
import hmac
import ipaddress
import os
from pathlib import Path

from schemas.errors import RailstepError

TOKEN_ENV = "RAILSTEP_API_TOKEN"
# Shorter tokens are accepted but warned about: 16 random characters is about 95 bits.
MIN_RECOMMENDED_TOKEN_CHARS = 16


class TokenError(RailstepError, ValueError):
    """The token configuration is unusable; the message never contains the token.

    Attribute `source`: where the token was looked for (the token file's path, the
    environment variable's name, or "--require-token"), never the token itself.
    """

    def __init__(self, message: str, source: str) -> None:
        super().__init__(message)
        self.source = source


class BearerToken:
    """A secret compared in constant time; ``repr`` and ``str`` never show it."""

    def __init__(self, secret: str) -> None:
        if not secret:
            raise TokenError("the api token is empty", "BearerToken")
        self._digest = _digest(secret)
        self.length = len(secret)

    def matches(self, presented: str | None) -> bool:
        """True if ``presented`` is the token, in time independent of where they differ.

        Both sides are hashed first so that compare_digest sees equal lengths: its time
        would otherwise tell the token's length.
        """
        candidate = _digest(presented or "")
        return hmac.compare_digest(candidate, self._digest) and presented is not None

    def __repr__(self) -> str:
        return "BearerToken(<hidden>)"

    __str__ = __repr__


def _digest(text: str) -> bytes:
    return hashlib.sha256(text.encode("utf-8", errors="surrogatepass")).digest()


def is_loopback_host(host: str) -> bool:
    """True for hosts only this machine can reach: localhost, 127.0.0.0/8, ::1."""
    if host.strip().lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False  # a host name other than localhost may resolve to anything


def read_token_file(path: str | Path) -> str:
    """The first line of ``path``, stripped; TokenError if unreadable or empty."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as error:
        raise TokenError(f"cannot read the token file {path}: {error}", str(path)) from None
    lines = text.strip().splitlines()
    token = lines[0].strip() if lines else ""
    if not token:
        raise TokenError(f"the token file {path} is empty", str(path))
    return token


def load_token(token_file: str | Path | None, environ: dict[str, str] | None = None) -> str | None:
    """The configured token (file first, then ``$RAILSTEP_API_TOKEN``), or None."""
    if token_file is not None:
        return read_token_file(token_file)
    value = (environ if environ is not None else os.environ).get(TOKEN_ENV, "").strip()
    return value or None


def check_token_policy(host: str, token: str | None, require_token: bool) -> None:
    """TokenError when a token is required (non-loopback host or ``require_token``) and
    none is configured."""
    if token is not None:
        return
    if not is_loopback_host(host):
        raise TokenError(
            f"refusing to serve on {host} without a token: anyone who reaches it could steer "
            f"the robot; set ${TOKEN_ENV} or pass --token-file",
            TOKEN_ENV,
        )
    if require_token:
        raise TokenError(
            f"--require-token given but no token: set ${TOKEN_ENV} or --token-file",
            "--require-token",
        )


def bearer_of(authorization: str | None) -> str | None:
    """The credentials of an ``Authorization: Bearer <token>`` header, else None."""
    if not authorization:
        return None
    scheme, _, credentials = authorization.strip().partition(" ")
    if scheme.lower() != "bearer" or not credentials.strip():
        return None
    return credentials.strip()
