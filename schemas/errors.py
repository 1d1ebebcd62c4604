"""The project's exception hierarchy: every error railstep raises on purpose derives from here."""


class RailstepError(Exception):
    """Base of every error railstep raises on purpose."""


class MessageError(RailstepError, ValueError):
    """A payload or key expression that does not fit the contract.

    The message always names the key expression and why it was refused.
    """


class KeyExprError(MessageError):
    """A key expression that does not belong to the railstep contract."""
