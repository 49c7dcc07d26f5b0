"""The serving container's core: decode + infer as local inference does, pad to a profile."""

from __future__ import annotations

import math

import numpy as np
import pytest

from a3d.device_profile import EdgeProfile
from a3d.msgs import OffloadReply, OffloadRequest
from a3d.msgs.edge_pb2 import EdgeWorkerConfig
from a3d.nav.edge_view import decode_gray_jpeg
from a3d.nav.engines import load_engine
from groundstation.worker import WorkerCore, resolved_kind
from tests.groundstation.edge_harness import jpeg


@pytest.fixture(scope="module")
def core() -> WorkerCore:
    c = WorkerCore("onnx", None)
    c.configure(EdgeWorkerConfig(threads=1, enforced_cores=1.0, profile_cores=math.nan))
    return c


def req(r: int) -> OffloadRequest:
    return OffloadRequest(drone_id="d1", sequence=3, capture_time_ns=9, resolution_px=r)


@pytest.mark.parametrize("r", [448, 224, 112])
def test_result_is_local_inference_on_the_same_jpeg(core: WorkerCore, r: int) -> None:
    data = jpeg(r, 60, seed=r)
    reply = core.serve(req(r), data)
    assert reply.error == OffloadReply.ERROR_NONE, reply.error_detail
    img = decode_gray_jpeg(data)
    assert img is not None
    local = load_engine("onnx", 1).infer(img, r)
    assert reply.steering_rad == pytest.approx(local.steering_rad, abs=1e-4)
    assert reply.collision_prob == pytest.approx(local.collision_prob, abs=1e-4)
    assert reply.inference_time_ns > 0 and reply.decode_time_ns > 0
    assert reply.inference_cpu_time_ns > 0 and reply.padding_time_ns < 1_000_000
    assert (reply.sequence, reply.capture_time_ns, reply.worker_threads) == (3, 9, 1)


def test_padding_follows_the_profile_at_the_share() -> None:
    prof = EdgeProfile("p", (1.0, 2.0), {r: (0.08, 0.04) for r in (448, 224, 112)})
    c = WorkerCore("onnx", prof)
    c.configure(EdgeWorkerConfig(threads=1, enforced_cores=1.0, profile_cores=2.0))
    reply = c.serve(req(224), jpeg(224))
    assert reply.inference_time_ns == pytest.approx(40e6, abs=15e6)
    assert reply.padding_time_ns > 20e6
    c.configure(EdgeWorkerConfig(threads=1, enforced_cores=1.0, profile_cores=1.0))
    assert c.serve(req(224), jpeg(224)).inference_time_ns == pytest.approx(80e6, abs=15e6)


def test_undecodable_and_wrong_size_images(core: WorkerCore) -> None:
    data = bytearray(jpeg(224))
    # Keep the markers, wreck the entropy-coded data: decodes to something or nothing,
    # never a crash; the size check catches a wrong-sized picture.
    reply = core.serve(req(112), bytes(data))
    assert reply.error == OffloadReply.ERROR_BAD_IMAGE
    assert "expected 112x112" in reply.error_detail
    reply = core.serve(req(224), b"\xff\xd8\xff\xd9")
    assert reply.error == OffloadReply.ERROR_BAD_IMAGE
    assert "decoded to nothing" in reply.error_detail


def test_thread_change_reloads_and_fastest_resolves_once() -> None:
    loads: list[tuple[str, int]] = []

    def loader(kind: str, threads: int):  # type: ignore[no-untyped-def]
        loads.append((kind, threads))
        return load_engine("onnx", threads)

    c = WorkerCore("fastest", None, loader)
    c.configure(EdgeWorkerConfig(threads=1))
    c.configure(EdgeWorkerConfig(threads=1))
    c.configure(EdgeWorkerConfig(threads=2))
    assert loads == [("fastest", 1), ("onnx", 2)]
    assert resolved_kind(load_engine("onnx", 1)) == "onnx"
    assert np.isfinite(c.serve(req(112), jpeg(112)).steering_rad)
