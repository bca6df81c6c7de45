"""The bridge's token: generated on first start into a file only its owner can read.

The token file holds one line, 43 URL-safe characters (256 random bits). It is written to a
temporary file that is 0600 from its creation (``mkstemp``: O_EXCL, a random name, so a stale
one left by a crash is no obstacle), then linked to its name, which fails if the name exists:
a half-written token never exists and a token another bridge made meanwhile is never
replaced. The directory holding it is created 0700 if missing (less what the umask takes);
missing directories above it get the default mode, as ``mkdir -p`` does. An existing file
that others can reach, or that is not a regular file, is refused, as ssh refuses a loose key.
"""

from __future__ import annotations

import hmac
import os
import secrets
import stat
import tempfile
from pathlib import Path

from ..kinematics.errors import InputError
from .user_dirs import user_dir


class TokenFileError(InputError):
    """The token file is unusable (permissions, content)."""


def default_token_file() -> Path:
    return user_dir("config") / "bridge-token"


def load_or_create_token(path: str | os.PathLike | None = None) -> tuple[str, bool]:
    """(token, created). Creates the file (0600; its directory 0700 if missing) if missing."""
    path = Path(path) if path is not None else default_token_file()
    if path.exists():
        return read_token(path), False
    # mode applies to the last directory only; parents=True makes the others with the default mode
    path.parent.mkdir(parents=True, exist_ok=True, mode=0o700)
    token = secrets.token_urlsafe(32)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)  # 0600, O_EXCL
    try:
        try:
            os.fchmod(fd, 0o600)  # exactly 0600: a umask such as 0277 would leave it 0400
            os.write(fd, (token + "\n").encode())
            os.fsync(fd)
        finally:
            os.close(fd)
        try:
            os.link(tmp, path)  # unlike rename, never replaces a token another bridge just made
        except FileExistsError:
            return read_token(path), False
        except OSError as e:
            raise TokenFileError("token_file", f"cannot create {path}: {e.strerror}") from None
    finally:
        os.unlink(tmp)
    return token, True


def read_token(path: str | os.PathLike) -> str:
    path = Path(path)
    try:
        mode = path.stat().st_mode
        if not stat.S_ISREG(mode):  # a FIFO would block the read for ever
            raise TokenFileError("token_file", f"{path} is not a regular file")
        text = path.read_text(encoding="utf-8").strip()
    except OSError as e:
        raise TokenFileError("token_file", f"cannot read {path}: {e.strerror}") from None
    except UnicodeDecodeError:
        raise TokenFileError("token_file", f"{path} does not hold a token (not UTF-8 text)") from None
    if os.name == "posix" and mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise TokenFileError("token_file", f"{path} is readable by others (mode {stat.S_IMODE(mode):o}); "
                                           f"run chmod 600 {path}")
    if not text or len(text) < 16 or any(c.isspace() for c in text):
        raise TokenFileError("token_file", f"{path} does not hold a token (one line of at least 16 characters)")
    return text


def token_matches(expected: str, given: str) -> bool:
    """Constant-time comparison (no timing side channel on the token)."""
    return hmac.compare_digest(expected.encode(), given.encode())
