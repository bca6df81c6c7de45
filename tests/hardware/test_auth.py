"""The bridge's token file (hardware/auth.py): created once, owner-only, refused when loose."""

import os
import stat
import threading

import pytest

from gaitdeck.hardware.auth import TokenFileError, default_token_file, load_or_create_token, read_token, token_matches


def mode_of(path) -> int:
    return stat.S_IMODE(os.stat(path).st_mode)


@pytest.fixture
def umask_022():
    old = os.umask(0o022)  # the usual umask: files would be world-readable by default
    yield
    os.umask(old)


def test_created_0600_with_its_parents(tmp_path, umask_022):
    path = tmp_path / "a" / "b" / "bridge-token"
    token, created = load_or_create_token(path)
    assert created
    assert mode_of(path) == 0o600
    assert mode_of(path.parent) == 0o700  # the token's own directory
    assert mode_of(path.parent.parent) == 0o755  # those above it: the default, as the docstring says
    assert path.read_text() == token + "\n"
    assert len(token) == 43 and all(c.isalnum() or c in "-_" for c in token)  # 256 bits, URL-safe
    assert [p.name for p in path.parent.iterdir()] == ["bridge-token"]  # no temporary left behind


@pytest.mark.parametrize("umask", [0o000, 0o022, 0o077, 0o277])
def test_the_token_file_is_0600_whatever_the_umask(tmp_path, umask):
    old = os.umask(umask)
    try:
        load_or_create_token(tmp_path / "token")
    finally:
        os.umask(old)
    assert mode_of(tmp_path / "token") == 0o600  # 0277 left it 0400


def test_the_token_is_private_from_its_first_byte(tmp_path, monkeypatch):
    """With no umask to help, the file the token is written into is already owner-only."""
    from gaitdeck.hardware import auth

    modes = []
    write = os.write

    def spy(fd, data):
        modes.append(stat.S_IMODE(os.fstat(fd).st_mode))
        return write(fd, data)

    monkeypatch.setattr(auth.os, "write", spy)
    old = os.umask(0)
    try:
        token, _ = load_or_create_token(tmp_path / "token")
    finally:
        os.umask(old)
    assert modes and all(m & 0o077 == 0 for m in modes), [oct(m) for m in modes]
    assert read_token(tmp_path / "token") == token


def test_a_temporary_left_by_a_crash_is_no_obstacle(tmp_path):
    """A crash between creating the temporary and renaming it left '.<name>.<pid>.tmp'; a bridge
    that starts again with the same pid (pid 1 in a container) could never create its token."""
    (tmp_path / f".token.{os.getpid()}.tmp").write_text("half")
    token, created = load_or_create_token(tmp_path / "token")
    assert created and read_token(tmp_path / "token") == token
    assert sorted(p.name for p in tmp_path.iterdir()) == [f".token.{os.getpid()}.tmp", "token"]


def test_a_token_another_bridge_made_meanwhile_is_kept(tmp_path, monkeypatch):
    """Two bridges starting at once: the second must not replace the first one's token (the
    first would run with a token no longer in the file)."""
    from gaitdeck.hardware import auth

    path = tmp_path / "token"
    theirs = "T" * 43
    real = auth.secrets.token_urlsafe

    def the_other_bridge_writes_first(n):
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        os.write(fd, (theirs + "\n").encode())
        os.close(fd)
        return real(n)

    monkeypatch.setattr(auth.secrets, "token_urlsafe", the_other_bridge_writes_first)
    token, created = load_or_create_token(path)
    assert (token, created) == (theirs, False)
    assert path.read_text() == theirs + "\n"
    assert [p.name for p in tmp_path.iterdir()] == ["token"]  # our temporary is gone


def test_a_token_path_that_is_not_a_file_is_refused_not_waited_on(tmp_path):
    fifo = tmp_path / "token"
    os.mkfifo(fifo, 0o600)
    result = []
    reader = threading.Thread(target=lambda: result.append(_refusal(fifo)), daemon=True)
    reader.start()
    reader.join(2.0)
    if reader.is_alive():  # let it go: a writer's open ends the reader's
        os.close(os.open(fifo, os.O_WRONLY | os.O_NONBLOCK))
        raise AssertionError("read_token blocked on a FIFO")
    assert "not a regular file" in result[0]


def _refusal(path) -> str:
    try:
        read_token(path)
    except TokenFileError as e:
        return str(e)
    return "accepted"


def test_reused_on_the_next_start(tmp_path):
    path = tmp_path / "token"
    first, created = load_or_create_token(path)
    again, created_again = load_or_create_token(path)
    assert created and not created_again and again == first
    assert read_token(path) == first


def test_tokens_differ_between_files(tmp_path):
    a, _ = load_or_create_token(tmp_path / "a")
    b, _ = load_or_create_token(tmp_path / "b")
    assert a != b


@pytest.mark.parametrize("mode", [0o644, 0o640, 0o604, 0o620, 0o660])
def test_a_file_others_can_reach_is_refused(tmp_path, mode):
    path = tmp_path / "token"
    path.write_text("x" * 43 + "\n")
    os.chmod(path, mode)
    with pytest.raises(TokenFileError) as info:
        read_token(path)
    assert "chmod 600" in str(info.value) and info.value.field == "token_file"
    with pytest.raises(TokenFileError):
        load_or_create_token(path)  # never silently replaced either
    assert path.read_text() == "x" * 43 + "\n"


@pytest.mark.parametrize("content", ["", "\n", "short\n", "x" * 15, "two words here and more\n",
                                     "x" * 30 + "\n" + "y" * 30 + "\n"])
def test_content_that_is_not_a_token_is_refused(tmp_path, content):
    path = tmp_path / "token"
    path.write_text(content)
    os.chmod(path, 0o600)
    with pytest.raises(TokenFileError) as info:
        read_token(path)
    assert "does not hold a token" in str(info.value)


def test_16_characters_are_enough_and_whitespace_around_is_ignored(tmp_path):
    path = tmp_path / "token"
    path.write_text("  " + "k" * 16 + "\n\n")
    os.chmod(path, 0o600)
    assert read_token(path) == "k" * 16


def test_a_binary_file_is_refused_as_a_token_file_error(tmp_path):
    path = tmp_path / "token"
    path.write_bytes(b"\xff\xfe" * 30)
    os.chmod(path, 0o600)
    with pytest.raises(TokenFileError):
        read_token(path)


def test_unreadable_paths(tmp_path):
    with pytest.raises(TokenFileError) as info:
        read_token(tmp_path / "missing")
    assert "cannot read" in str(info.value)
    (tmp_path / "dir").mkdir(mode=0o700)
    with pytest.raises(TokenFileError):
        read_token(tmp_path / "dir")


def test_default_location(monkeypatch, tmp_path):
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path))
    assert default_token_file() == tmp_path / "gaitdeck" / "bridge-token"
    token, created = load_or_create_token()
    assert created and read_token(tmp_path / "gaitdeck" / "bridge-token") == token


def test_token_matches():
    t = "A" * 43
    assert token_matches(t, t)
    assert not token_matches(t, "A" * 42 + "B")
    assert not token_matches(t, "")
    assert not token_matches(t, t + "A")
    assert not token_matches(t, "\u00e9" * 43)  # non-ASCII is compared, not an error


def test_token_compare_is_constant_time(monkeypatch):
    """The comparison is hmac.compare_digest's (its time does not depend on where the guess
    first differs), on the whole values, never a short-circuiting ==."""
    import hmac

    from gaitdeck.hardware import auth

    calls = []
    real = hmac.compare_digest

    def spy(a, b):
        calls.append((a, b))
        return real(a, b)

    monkeypatch.setattr(auth.hmac, "compare_digest", spy)
    assert not token_matches("Q" * 43, "Q" * 42 + "R")
    assert token_matches("Q" * 43, "Q" * 43)
    assert calls == [(b"Q" * 43, b"Q" * 42 + b"R"), (b"Q" * 43, b"Q" * 43)]
