"""Robot backends by name, each registered when its import succeeds (qpsolvers' pattern).

`robot_sim.backend` defines the interface only; the implementations import it, and this module
imports them, so nothing imports back up. A backend module is imported the first time it is
asked for (or the installed ones are listed), not when this module is imported: importing
pybullet prints its build banner, which `railstep ... --help` has no business showing. A backend
whose import fails (its simulator not installed) is not registered; asking for it raises
`BackendNotFound`, which lists the backends that are installed and why this one is not.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any

from robot_sim.backend import RobotBackend
from schemas.errors import RailstepError

BackendFactory = Callable[..., RobotBackend]

#: The backends railstep ships: name -> "module:class". Their order is the order listed.
BUILTIN_BACKENDS: dict[str, str] = {
    "pybullet": "robot_sim.pybullet_backend:PyBulletBackend",
    "kinematic": "robot_sim.kinematic_backend:KinematicBackend",
}

_registered: dict[str, BackendFactory] = {}
_unavailable: dict[str, str] = {}  # name -> why its import failed


class BackendNotFound(RailstepError, ValueError):
    """No backend of that name is installed.

    Attributes: `name` (asked for), `available` (names that can be built now) and
    `unavailable` (name -> why its import failed, for known backends not installed).
    """

    def __init__(self, name: str, available: tuple[str, ...], unavailable: dict[str, str]) -> None:
        self.name, self.available, self.unavailable = name, available, dict(unavailable)
        why = f"not installed ({unavailable[name]})" if name in unavailable else "unknown"
        super().__init__(
            f"robot backend {name!r}: {why}; installed: {', '.join(available) or 'none'}"
        )


def register_backend(name: str, factory: BackendFactory) -> None:
    """Make `factory(**kwargs)` buildable as backend `name` (replaces one of that name)."""
    _registered[name] = factory
    _unavailable.pop(name, None)


def _try_builtin(name: str) -> None:
    """Import builtin backend `name` once: registered if it imports, else noted unavailable."""
    if name in _registered or name in _unavailable or name not in BUILTIN_BACKENDS:
        return
    module_name, class_name = BUILTIN_BACKENDS[name].split(":")
    try:
        module = importlib.import_module(module_name)
    except ImportError as error:
        _unavailable[name] = str(error)
        return
    register_backend(name, getattr(module, class_name))


def backend_names() -> tuple[str, ...]:
    """Every backend name railstep knows (builtin or registered), installed or not: the
    choices a command line offers; `make_backend` says which of them is missing."""
    return tuple(dict.fromkeys([*BUILTIN_BACKENDS, *_registered]))


def available_backends() -> tuple[str, ...]:
    """The backends that can be built here (imports every builtin one not yet tried)."""
    for name in BUILTIN_BACKENDS:
        _try_builtin(name)
    return tuple(name for name in backend_names() if name in _registered)


def make_backend(name: str, **kwargs: Any) -> RobotBackend:
    """Build backend `name` ("pybullet", "kinematic" or a registered one); kwargs go to its
    constructor. BackendNotFound if it is unknown or not installed."""
    _try_builtin(name)
    factory = _registered.get(name)
    if factory is None:
        raise BackendNotFound(name, available_backends(), _unavailable)
    return factory(**kwargs)
