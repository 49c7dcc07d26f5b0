"""CURVE: only drones whose public keys are on the allowlist are served."""

from __future__ import annotations

import asyncio
import logging
import os
import shutil
from pathlib import Path

import pytest

from a3d.curve_keys import (
    ALLOW_READABLE_ENV,
    generate_keypair,
    load_allowlist,
    load_keypair,
    load_public_key,
    new_keypair,
    secret_pipe,
    write_public_key,
)
from a3d.errors import ConfigError
from a3d.msgs import OffloadReply
from a3d.options.types import secret_file
from groundstation.endpoints import is_loopback
from onboard.io.offload_client import OffloadClientConfig, OffloadStatus
from tests.groundstation.edge_harness import client, jpeg, offload, running_server, wait_for

pytestmark = pytest.mark.hil


@pytest.fixture(scope="module")
def keys(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("keys")
    for name in ("edge", "d1", "d2", "stranger"):
        generate_keypair(d, name)
    allow = d / "allow"
    allow.mkdir()
    for name in ("d1", "d2"):
        shutil.copy(d / f"{name}.key", allow / f"{name}.key")
    return d


def test_a_secret_key_through_a_pipe_never_touches_a_file(tmp_path: Path) -> None:
    pair = new_keypair()
    public = write_public_key(tmp_path, "d7", pair.public)
    assert load_public_key(public) == pair.public
    fd = secret_pipe(pair)
    try:
        path = secret_file("drone secret key")(f"/dev/fd/{fd}")  # the option does not read it
        assert load_keypair(path) == pair
    finally:
        os.close(fd)
    assert list(tmp_path.iterdir()) == [public]
    assert b"secret" not in public.read_bytes()


def test_key_files(keys: Path, tmp_path: Path) -> None:
    pair = load_keypair(keys / "d1.key_secret")
    assert load_public_key(keys / "d1.key") == pair.public
    assert (keys / "d1.key_secret").stat().st_mode & 0o077 == 0
    assert set(load_allowlist(keys / "allow").values()) == {"d1", "d2"}
    with pytest.raises(ConfigError, match="exists"):
        generate_keypair(keys, "d1")
    with pytest.raises(ConfigError, match="no secret key"):
        load_keypair(keys / "d1.key")
    with pytest.raises(ConfigError, match=r"holds no public \.key files"):
        load_allowlist(tmp_path)
    with pytest.raises(ConfigError, match="must be 1-64"):
        generate_keypair(tmp_path, "../evil")


def test_a_secret_key_others_can_read_is_refused_unless_allowed(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    files = generate_keypair(tmp_path, "d1")
    files.secret.chmod(0o644)
    monkeypatch.delenv(ALLOW_READABLE_ENV, raising=False)
    with pytest.raises(ConfigError, match=r"readable by other users \(mode 0644\).*chmod 600"):
        load_keypair(files.secret)
    monkeypatch.setenv(ALLOW_READABLE_ENV, "1")
    with caplog.at_level(logging.WARNING, logger="a3d.curve_keys"):
        pair = load_keypair(files.secret)
    assert len(pair.secret) == 40 and "readable by other users" in caplog.text
    monkeypatch.delenv(ALLOW_READABLE_ENV)
    files.secret.chmod(0o600)
    assert load_keypair(files.secret) == pair


def test_only_allowlisted_keys_are_served(keys: Path) -> None:
    async def run() -> None:
        async with running_server(
            insecure=False, server_key=keys / "edge.key_secret", allow_keys=keys / "allow"
        ) as server:
            edge_pub = load_public_key(keys / "edge.key")

            def curve(name: str) -> dict[str, object]:
                return {
                    "server_public_key": edge_pub,
                    "client_keys": load_keypair(keys / f"{name}.key_secret"),
                }

            async with client(server, "d1", **curve("d1")) as good:
                res = await offload(good, jpeg(), deadline_s=30)
                assert res.ok, res.detail
                # The allocation PUB is a CURVE server too.
                await wait_for(lambda: good.counters.allocations >= 1, what="an allocation")

                # An unlisted key: ZAP refuses the handshake; nothing reaches the server.
                async with client(server, "stranger", wait=False, **curve("stranger")) as stranger:
                    await wait_for(lambda: stranger.auth_error is not None, what="refusal")
                    res = await offload(stranger, jpeg(), deadline_s=0.5)
                    assert res.status is OffloadStatus.UNREACHABLE
                    assert "allowlist" in res.detail
                # Plain TCP to a CURVE server: no handshake either.
                async with client(server, "d1", wait=False) as plain:
                    res = await offload(plain, jpeg(), deadline_s=0.5)
                    assert res.status in (OffloadStatus.UNREACHABLE, OffloadStatus.TIMEOUT)
                # A listed key claiming another drone's id.
                async with client(server, "d1", **curve("d2")) as liar:
                    res = await offload(liar, jpeg(), deadline_s=5)
                    assert res.status is OffloadStatus.EDGE_ERROR
                    assert res.reply is not None
                    assert res.reply.error == OffloadReply.ERROR_UNKNOWN_DRONE
                    assert "belongs to 'd2'" in res.detail
                res = await offload(good, jpeg(), deadline_s=30)
                assert res.ok, res.detail
            stats = server.stats().counters
            assert stats["auth_denied"] >= 1
            assert stats["error_unknown_drone"] == 1
            assert "stranger" not in {d.drone_id for d in server.stats().drones}

    asyncio.run(run())


def test_curve_config_errors(keys: Path) -> None:
    from groundstation.config import EdgeServerConfig

    with pytest.raises(ConfigError, match="pass --insecure"):
        EdgeServerConfig().validate()
    with pytest.raises(ConfigError, match="--insecure takes no"):
        EdgeServerConfig(insecure=True, server_key=keys / "edge.key_secret").validate()
    with pytest.raises(ConfigError, match=r"both the edge's \.key"):
        OffloadClientConfig.from_key_files("tcp://x:1", "d1", keys / "edge.key", None)


def test_is_loopback() -> None:
    for ep in ("tcp://127.0.0.1:5570", "tcp://127.3.0.1:1", "tcp://[::1]:5570", "ipc:///tmp/x"):
        assert is_loopback(ep), ep
    for ep in ("tcp://0.0.0.0:5570", "tcp://192.168.1.4:5570", "tcp://[::]:5570"):
        assert not is_loopback(ep), ep


def test_insecure_on_a_non_loopback_address_is_a_warning_naming_it(
    caplog: pytest.LogCaptureFixture,
) -> None:
    async def run() -> str:
        async with running_server(bind="tcp://0.0.0.0:*") as server:
            return server.endpoint

    with caplog.at_level(logging.INFO, logger="groundstation.server"):
        endpoint = asyncio.run(run())
    warned = [r for r in caplog.records if r.levelno == logging.WARNING and "INSECURE" in r.msg]
    assert [r.getMessage().split(" on ")[1].split(",")[0] for r in warned] == [endpoint]
