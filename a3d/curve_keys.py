"""CURVE key pairs for the drone-edge link, in ZeroMQ's certificate file format.

``a3d keys gen NAME --out DIR`` writes ``DIR/NAME.key`` (the public key: hand it to the
other side) and ``DIR/NAME.key_secret`` (public + secret key, mode 0600: keep it on the
machine it names). These are the files ``zmq.auth`` reads, so ZeroMQ's own tools work on
them. The edge server's allowlist is a directory of drones' public ``.key`` files; a
drone's id is the name its key is filed under.

A secret key file that other users may read is refused, as OpenSSH refuses such a
private key: anyone who can read it can pose as that drone or that edge, and a warning
scrolls past unread on a drone that starts at boot. ``A3D_ALLOW_READABLE_KEYS=1``
overrides it (the key is then used with a warning); it is an environment variable
because every command that loads a key (``edge serve``, ``onboard fly``, the processes
``hil run`` starts) goes through this one loader.

A secret key may also come through a pipe (``--drone-secret /dev/fd/N``): ``hil run``
makes each flight's keys in memory and hands every process its secret that way
(:func:`secret_pipe`), so a killed runner leaves no secret on disk.
"""

from __future__ import annotations

import logging
import os
import re
import stat
from dataclasses import dataclass, field
from pathlib import Path

from a3d.errors import ConfigError
from a3d.options.settings import option
from a3d.options.types import output_path, parsed_by

log = logging.getLogger(__name__)

NAME_RE = re.compile(r"[A-Za-z0-9_.-]{1,64}")
ALLOW_READABLE_ENV = "A3D_ALLOW_READABLE_KEYS"


@dataclass(frozen=True)
class KeyPair:
    public: bytes  # Z85, 40 bytes
    secret: bytes  # Z85, 40 bytes


@dataclass(frozen=True)
class KeyFiles:
    public: Path
    secret: Path


def check_key_name(name: str) -> None:
    if not NAME_RE.fullmatch(name):
        raise ConfigError(f"key name {name!r} must be 1-64 of [A-Za-z0-9_.-] (it is the id)")


def check_new_keypair(directory: str | Path, name: str, *, overwrite: bool = False) -> KeyFiles:
    """The files a new pair ``name`` would be; ConfigError if they exist (not ``overwrite``)."""
    check_key_name(name)
    d = Path(directory)
    files = KeyFiles(d / f"{name}.key", d / f"{name}.key_secret")
    if not overwrite and (files.public.exists() or files.secret.exists()):
        raise ConfigError(f"{files.public} or {files.secret} exists; pass --force to replace")
    return files


def generate_keypair(directory: str | Path, name: str, *, overwrite: bool = False) -> KeyFiles:
    """Make a new key pair ``directory/name.key`` + ``name.key_secret``."""
    import zmq.auth

    files = check_new_keypair(directory, name, overwrite=overwrite)
    d = Path(directory)
    try:
        d.mkdir(parents=True, exist_ok=True)
        old = os.umask(0o077)
        try:
            zmq.auth.create_certificates(str(d), name)
        finally:
            os.umask(old)
        files.public.chmod(0o644)
        files.secret.chmod(0o600)
    except OSError as exc:
        raise ConfigError(f"cannot write keys to {d}: {exc.strerror}") from None
    return files


def new_keypair() -> KeyPair:
    """A fresh CURVE key pair, in memory only."""
    import zmq

    public, secret = zmq.curve_keypair()
    return KeyPair(public, secret)


def certificate_text(public: bytes, secret: bytes | None = None) -> bytes:
    """A ZeroMQ certificate (the format ``zmq.auth`` writes and reads)."""
    lines = [b"metadata", b"curve", b'    public-key = "' + public + b'"']
    if secret is not None:
        lines.append(b'    secret-key = "' + secret + b'"')
    return b"\n".join(lines) + b"\n"


def write_public_key(directory: str | Path, name: str, public: bytes) -> Path:
    """``directory/name.key``: a public key to hand to the other side (or an allowlist)."""
    check_key_name(name)
    path = Path(directory) / f"{name}.key"
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(certificate_text(public))
    except OSError as exc:
        raise ConfigError(f"cannot write {path}: {exc.strerror}") from None
    return path


def secret_pipe(pair: KeyPair) -> int:
    """The read end of a pipe that holds ``pair`` as a certificate and nothing else.

    Pass it to one child (``pass_fds``) as ``/dev/fd/N``; the child reads it once. The
    text (about 150 bytes) fits the pipe's buffer, so the write does not block, and the
    write end is closed here: the secret never touches a file system.
    """
    read_fd, write_fd = os.pipe()
    try:
        os.write(write_fd, certificate_text(pair.public, pair.secret))
    finally:
        os.close(write_fd)
    return read_fd


def is_pipe(path: Path) -> bool:
    try:
        return stat.S_ISFIFO(path.stat().st_mode)
    except OSError:
        return False


def _load(path: Path) -> tuple[bytes, bytes | None]:
    import zmq.auth

    if not (path.is_file() or is_pipe(path)):
        raise ConfigError(f"no key file {path}")
    try:
        public, secret = zmq.auth.load_certificate(str(path))
    except (OSError, ValueError) as exc:
        raise ConfigError(f"{path}: not a ZeroMQ certificate file ({exc})") from None
    if public is None or len(public) != 40:
        raise ConfigError(f"{path}: has no valid public-key line")
    return public, secret


def load_public_key(path: str | Path) -> bytes:
    return _load(Path(path))[0]


def check_secret_mode(path: Path, mode: int, allow_readable: bool) -> str | None:
    """Why a secret key file with permission bits ``mode`` must not be used (None: it
    may). With ``allow_readable`` the same reason is a warning, returned too."""
    if os.name != "posix" or not mode & (stat.S_IRWXG | stat.S_IRWXO):
        return None
    why = (
        f"secret key {path} is readable by other users (mode {stat.S_IMODE(mode):04o}); "
        f"run: chmod 600 {path}"
    )
    if not allow_readable:
        raise ConfigError(f"{why} (or set {ALLOW_READABLE_ENV}=1 to use it anyway)")
    return why


def load_keypair(path: str | Path) -> KeyPair:
    """A ``.key_secret`` file's public and secret key (refused when other users may read
    it, unless ``A3D_ALLOW_READABLE_KEYS=1``)."""
    p = Path(path)
    public, secret = _load(p)
    if secret is None or len(secret) != 40:
        raise ConfigError(f"{path}: has no secret key (use the .key_secret file)")
    allow = os.environ.get(ALLOW_READABLE_ENV, "") not in ("", "0")
    warning = check_secret_mode(p, p.stat().st_mode, allow)
    if warning is not None:
        log.warning("%s; used because %s is set", warning, ALLOW_READABLE_ENV)
    return KeyPair(public, secret)


def load_allowlist(directory: str | Path) -> dict[bytes, str]:
    """Public key (Z85) -> name, for every ``*.key`` file in ``directory``."""
    d = Path(directory)
    if not d.is_dir():
        raise ConfigError(f"allowlist {d} is not a directory of public .key files")
    keys: dict[bytes, str] = {}
    for path in sorted(d.glob("*.key")):
        name = path.stem
        check_key_name(name)
        public = load_public_key(path)
        if public in keys:
            raise ConfigError(f"{path}: same public key as {keys[public]}.key")
        keys[public] = name
    if not keys:
        raise ConfigError(f"allowlist {d} holds no public .key files")
    return keys


@dataclass(frozen=True, kw_only=True)
class KeyGenSettings:
    """``a3d keys gen``'s options."""

    names: tuple[str, ...] = field(
        metadata=option(
            "key name = drone id, or 'edge'",
            positional=True,
            nargs="+",
            metavar="NAME",
            type=parsed_by(check_key_name, "key name"),
            to_field=tuple,
        )
    )
    out: Path = field(
        default=Path("keys"),
        metadata=option(
            "folder to write the keys into",
            aliases=("--dir",),
            type=output_path("key folder", folder=True),
        ),
    )
    force: bool = field(
        default=False, metadata=option("replace existing key files", negatable=False)
    )


def generate_keys(s: KeyGenSettings) -> None:
    """``a3d keys gen``: a pair for each name, the files printed; every name is checked
    (given twice, files that exist) before any pair is written, so nothing is half done."""
    twice = sorted({n for n in s.names if s.names.count(n) > 1})
    if twice:  # the second pair would replace the first one just written
        raise ConfigError(f"key name {twice[0]!r} given twice: one pair per name")
    for name in s.names:
        check_new_keypair(s.out, name, overwrite=s.force)
    for name in s.names:
        files = generate_keypair(s.out, name, overwrite=s.force)
        print(f"{files.public}  (public)\n{files.secret}  (secret, keep it here)")
