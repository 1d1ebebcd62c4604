"""The bus credentials of a railstep state directory: made on ``railstep up``'s first start.

``<state>/zenoh/`` (mode 0700) holds ``credentials.txt``, the router's dictionary
(``user:password`` per line), and ``<user>.json5``, each client template of
``deploy/zenoh/clients`` with its password (for ``ZENOH_CONFIG`` elsewhere), all mode 0600,
written by ``deploy/zenoh/make_secrets.py`` (one writer of secrets for ``railstep up`` and
the compose init service alike). Clients find them with
``services.common.zenoh_config.with_credentials``.
"""

from __future__ import annotations

import importlib.util
import stat
from pathlib import Path
from types import ModuleType

from services.common.errors import ZenohConfigError
from services.common.zenoh_config import (
    CREDENTIALS_FILE,
    DEPLOY_ZENOH_DIR,
    credentials_dir,
    read_credentials,
)


def _make_secrets() -> ModuleType:
    """deploy/zenoh/make_secrets.py, a standalone script, loaded as a module."""
    path = DEPLOY_ZENOH_DIR / "make_secrets.py"
    spec = importlib.util.spec_from_file_location("railstep_make_secrets", path)
    if spec is None or spec.loader is None or not path.is_file():
        raise ZenohConfigError(f"{path} is missing: run railstep up from a railstep checkout")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def ensure_credentials(state: Path) -> tuple[Path, bool]:
    """The router dictionary of state directory ``state``, written first if it is missing or
    lacks a user of the templates (every password is then new); and whether it was written.

    ZenohConfigError if it cannot be written or is readable by others (a copied or
    hand-made file: fix its mode, or delete the directory to start afresh).
    """
    out = credentials_dir(state)
    dictionary = out / CREDENTIALS_FILE
    make_secrets = _make_secrets()
    users = set(make_secrets.users(DEPLOY_ZENOH_DIR / "clients"))
    if users <= set(read_credentials(dictionary)):
        mode = dictionary.stat().st_mode
        if mode & (stat.S_IRWXG | stat.S_IRWXO):
            raise ZenohConfigError(
                f"{dictionary} is readable by others (mode {stat.filemode(mode)}): chmod 600 it"
            )
        return dictionary, False
    try:
        state.mkdir(parents=True, exist_ok=True, mode=0o700)
        make_secrets.make_secrets(out, force=True)
    except OSError as error:
        raise ZenohConfigError(f"cannot write the bus credentials in {out}: {error}") from error
    return dictionary, True
