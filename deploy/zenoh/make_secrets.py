"""Write the zenoh credentials of a railstep deployment: ``python deploy/zenoh/make_secrets.py``.

Into ``secrets/`` beside this file (or ``--out DIR``): ``credentials.txt``, the router's
dictionary (``user:password`` per line), and ``<user>.json5``, each client template of
``clients/`` with its password filled in. Passwords are 32 random URL-safe characters
(``secrets.token_urlsafe``); files are created mode 0600, the directory 0700. Existing files
are kept unless ``--force`` (an error, exit 2, unless ``--keep``: then nothing is written and it
exits 0, as the compose ``secrets`` service does on every start): rotating passwords means
restarting every client. ``--uid``
hands the files to the user the containers run as (the image's ``railstep`` user is uid 1000):
mode 0600 files are readable by their owner only.

Only the standard library: it runs before anything is installed.
"""

import argparse
import os
import secrets
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
PLACEHOLDER = "REPLACE_WITH_MAKE_SECRETS"
PASSWORD_BYTES = 24  # 32 URL-safe characters, 192 bits


def users(templates: Path) -> list[str]:
    """The user names: one per client template ``clients/<user>.json5``."""
    return sorted(path.stem for path in templates.glob("*.json5"))


def write_private(path: Path, text: str) -> None:
    """Write ``text`` to ``path``, readable by its owner only from the first byte on."""
    descriptor = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(descriptor, "w", encoding="utf-8") as out:
        out.write(text)


def make_secrets(
    out: Path, templates: Path = HERE / "clients", force: bool = False, uid: int | None = None
) -> Path:
    """Write credentials.txt and one client config per user into ``out``; its dictionary."""
    dictionary = out / "credentials.txt"
    if dictionary.exists() and not force:
        raise FileExistsError(f"{dictionary} exists: pass --force to replace every password")
    out.mkdir(parents=True, exist_ok=True, mode=0o700)
    lines = []
    for user in users(templates):
        password = secrets.token_urlsafe(PASSWORD_BYTES)
        template = (templates / f"{user}.json5").read_text(encoding="utf-8")
        if PLACEHOLDER not in template:
            raise ValueError(f"{templates / user}.json5 has no {PLACEHOLDER} to fill")
        write_private(out / f"{user}.json5", template.replace(PLACEHOLDER, password))
        lines.append(f"{user}:{password}\n")
    write_private(dictionary, "".join(lines))
    if uid is not None:
        for path in (out, *out.iterdir()):
            os.chown(path, uid, -1)
    return dictionary


def main(argv: list[str] | None = None) -> int:
    """Write the router's credentials dictionary and each user's client config with a fresh
    password; exit status."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=HERE / "secrets", help="default ./secrets")
    parser.add_argument("--force", action="store_true", help="replace existing passwords")
    parser.add_argument("--keep", action="store_true", help="existing passwords: keep, exit 0")
    parser.add_argument("--uid", type=int, default=None, help="owner of the files (needs root)")
    args = parser.parse_args(argv)
    if args.keep and not args.force and (args.out / "credentials.txt").exists():
        print(f"kept the credentials in {args.out}")
        return 0
    try:
        dictionary = make_secrets(args.out, force=args.force, uid=args.uid)
    except (OSError, ValueError) as error:
        print(f"make_secrets: {error}", file=sys.stderr)
        return 2
    print(f"wrote {dictionary} and {len(users(HERE / 'clients'))} client configs in {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
