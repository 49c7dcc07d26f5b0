"""The drone-edge link in the kernel: a network namespace per drone, joined to the host
by a veth pair, shaped by ``tc`` with the bandwidth trace replayed onto the qdisc.

Root only. Everything the drone process sends leaves its namespace through the veth, so
the whole drone (ZeroMQ, and anything else it talks) sees the shaped link, unlike the
user-space proxy.

The qdisc is ``netem`` (rate, delay and loss) where the kernel has ``sch_netem``; where
it does not (as on the Firecracker kernel of our CI machines) it is ``tbf`` (rate only)
and :func:`kernel_link_features` says that delay and loss are not emulated. Neither can
run at rate 0, so a zero-throughput stretch of a trace is replayed at
:data:`MIN_RATE_MBIT_S`: practically no throughput, but TCP keeps its connection instead
of backing off for minutes.
"""

from __future__ import annotations

import asyncio
import logging
import os
import shutil
import subprocess
import time
from dataclasses import dataclass, field

from a3d.errors import A3DError
from sim.traces.trace import BandwidthTrace

log = logging.getLogger(__name__)

MIN_RATE_MBIT_S = 0.008
_SUBNET = "10.203"
_MGMT_SUBNET = "10.204"


class LinkUnavailable(A3DError):
    """Namespaces or tc cannot be used here; the message says why."""


def _run(*args: str, check: bool = True) -> subprocess.CompletedProcess[str]:
    res = subprocess.run(list(args), capture_output=True, text=True, timeout=10)
    if check and res.returncode != 0:
        raise LinkUnavailable(f"`{' '.join(args)}` failed: {res.stderr.strip() or res.stdout}")
    return res


@dataclass(frozen=True)
class KernelLinkFeatures:
    unavailable: str | None  # why namespaces + tc cannot be used; None when they can
    netem: bool  # delay and loss (sch_netem); without it only the rate is shaped


_features: KernelLinkFeatures | None = None


def kernel_link_features() -> KernelLinkFeatures:
    """What this machine's kernel offers for the namespace link (probed once)."""
    global _features
    if _features is None:
        _features = _probe()
    return _features


def _probe() -> KernelLinkFeatures:
    if os.geteuid() != 0:
        return KernelLinkFeatures("needs root (network namespaces and tc)", False)
    for tool in ("ip", "tc"):
        if shutil.which(tool) is None:
            return KernelLinkFeatures(f"`{tool}` not found (install iproute2)", False)
    probe = f"a3d-probe-{os.getpid()}"
    res = _run("ip", "netns", "add", probe, check=False)
    if res.returncode != 0:
        reason = f"cannot create a network namespace: {res.stderr.strip()}"
        return KernelLinkFeatures(reason, False)
    try:
        netem = _probe_qdisc(probe, "netem", "delay", "1ms")
        tbf = ("tbf", "rate", "1mbit", "burst", "4kb", "latency", "100ms")
        if not netem and not _probe_qdisc(probe, *tbf):
            return KernelLinkFeatures("neither tc netem nor tc tbf works in this kernel", False)
    finally:
        _run("ip", "netns", "del", probe, check=False)
    return KernelLinkFeatures(None, netem)


def _probe_qdisc(namespace: str, *qdisc: str) -> bool:
    res = _run(
        "ip",
        "netns",
        "exec",
        namespace,
        "tc",
        "qdisc",
        "replace",
        "dev",
        "lo",
        "root",
        *qdisc,
        check=False,
    )
    return res.returncode == 0


@dataclass
class NetnsLink:
    """One drone's namespace and veth pair. ``index`` (0-250) picks the subnet.

    With ``management``, a second, unshaped veth pair joins the namespace to the host
    too: for what is not the drone-edge radio link (a HIL runner watching the simulator's
    pose), so that it neither takes the link's bandwidth nor is slowed by it.
    """

    index: int
    delay_s: float = 0.010
    loss_frac: float = 0.0
    tag: str = field(default_factory=lambda: str(os.getpid()))
    management: bool = False
    _up: bool = False

    @property
    def namespace(self) -> str:
        return f"a3d-{self.tag}-d{self.index}"

    @property
    def host_if(self) -> str:
        return f"a3h{self.tag[-6:]}{self.index}"[:15]

    @property
    def drone_if(self) -> str:
        return f"a3d{self.tag[-6:]}{self.index}"[:15]

    @property
    def host_ip(self) -> str:
        """The address the drone uses to reach the edge on the host."""
        return f"{_SUBNET}.{self.index}.1"

    @property
    def drone_ip(self) -> str:
        return f"{_SUBNET}.{self.index}.2"

    @property
    def management_ip(self) -> str:
        """The drone's address on the unshaped management pair (``management=True``)."""
        return f"{_MGMT_SUBNET}.{self.index}.2"

    def exec_prefix(self) -> list[str]:
        """Prefix a command with this to run it inside the drone's namespace."""
        return ["ip", "netns", "exec", self.namespace]

    def _qdisc_args(self, rate_mbit_s: float | None) -> list[str]:
        """The root qdisc for one direction; None rate: delay and loss only."""
        rate = None if rate_mbit_s is None else max(rate_mbit_s, MIN_RATE_MBIT_S)
        if kernel_link_features().netem:
            args = ["netem", "delay", f"{self.delay_s * 1000:.3f}ms"]
            if self.loss_frac > 0:
                args += ["loss", f"{self.loss_frac * 100:.4f}%"]
            if rate is not None:
                args += ["rate", f"{rate * 1000:.1f}kbit"]
            return args
        if rate is None:
            return ["pfifo", "limit", "1000"]
        # tbf needs a bucket of at least one full frame, and enough for its timer tick.
        burst = max(3028, round(rate * 1e6 / 8 * 0.005))
        return ["tbf", "rate", f"{rate * 1000:.1f}kbit", "burst", str(burst), "latency", "500ms"]

    def create(self, initial_rate_mbit_s: float | None = None) -> None:
        features = kernel_link_features()
        if features.unavailable is not None:
            raise LinkUnavailable(f"the namespace link cannot run here: {features.unavailable}")
        if not features.netem and (self.delay_s > 0 or self.loss_frac > 0):
            log.warning(
                "this kernel has no sch_netem: the namespace link shapes the rate "
                "only; delay and loss are not emulated"
            )
        if not 0 <= self.index <= 250:
            raise LinkUnavailable(f"netem link index {self.index} out of range 0-250")
        ns, h, d = self.namespace, self.host_if, self.drone_if
        _run("ip", "netns", "add", ns)
        self._up = True
        try:
            _run("ip", "link", "add", h, "type", "veth", "peer", "name", d)
            _run("ip", "link", "set", d, "netns", ns)
            _run("ip", "addr", "add", f"{self.host_ip}/30", "dev", h)
            _run("ip", "link", "set", h, "up")
            _run(*self.exec_prefix(), "ip", "addr", "add", f"{self.drone_ip}/30", "dev", d)
            _run(*self.exec_prefix(), "ip", "link", "set", d, "up")
            _run(*self.exec_prefix(), "ip", "link", "set", "lo", "up")
            # Uplink (drone -> edge): egress of the drone's end, at the trace's rate.
            _run(
                *self.exec_prefix(),
                "tc",
                "qdisc",
                "replace",
                "dev",
                d,
                "root",
                *self._qdisc_args(initial_rate_mbit_s),
            )
            # Downlink: delay and loss only (replies are a few hundred bytes).
            _run("tc", "qdisc", "replace", "dev", h, "root", *self._qdisc_args(None))
            if self.management:
                mh, md = f"{h}m"[:15], f"{d}m"[:15]
                _run("ip", "link", "add", mh, "type", "veth", "peer", "name", md)
                _run("ip", "link", "set", md, "netns", ns)
                _run("ip", "addr", "add", f"{_MGMT_SUBNET}.{self.index}.1/30", "dev", mh)
                _run("ip", "link", "set", mh, "up")
                _run(
                    *self.exec_prefix(), "ip", "addr", "add", f"{self.management_ip}/30", "dev", md
                )
                _run(*self.exec_prefix(), "ip", "link", "set", md, "up")
        except BaseException:
            self.destroy()
            raise

    def set_rate(self, rate_mbit_s: float) -> None:
        _run(
            *self.exec_prefix(),
            "tc",
            "qdisc",
            "replace",
            "dev",
            self.drone_if,
            "root",
            *self._qdisc_args(rate_mbit_s),
        )

    def destroy(self) -> None:
        """Remove the namespace (which removes the veth pair with it). Idempotent."""
        if not self._up:
            return
        self._up = False
        _run("ip", "netns", "del", self.namespace, check=False)
        for ifname in (self.host_if, f"{self.host_if}m"[:15]):
            _run("ip", "link", "del", ifname, check=False)

    def __enter__(self) -> NetnsLink:
        self.create()
        return self

    def __exit__(self, *exc: object) -> None:
        self.destroy()


async def replay_trace(link: NetnsLink, trace: BandwidthTrace, t0_ns: int) -> None:
    """Change the uplink's rate at every sample of ``trace`` (trace time 0 = ``t0_ns``)."""
    times, rates, period = trace.time_s, trace.throughput_mbit_s, trace.period_s
    k = 0
    while True:
        lap, i = divmod(k, len(times))
        at_ns = t0_ns + round((lap * period + times[i]) * 1e9)
        wait = (at_ns - time.monotonic_ns()) / 1e9
        if wait > 0:
            await asyncio.sleep(wait)
        # tc is a subprocess: keep it off the event loop.
        await asyncio.to_thread(link.set_rate, float(rates[i]))
        k += 1


def sweep_stale_namespaces() -> list[str]:
    """Delete namespaces left by a3d processes that no longer exist."""
    res = _run("ip", "netns", "list", check=False)
    removed = []
    for line in res.stdout.splitlines():
        name = line.split()[0] if line.strip() else ""
        parts = name.split("-")
        stale = len(parts) == 3 and parts[0] == "a3d" and parts[1].isdigit()
        if stale and not os.path.exists(f"/proc/{parts[1]}"):
            _run("ip", "netns", "del", name, check=False)
            removed.append(name)
    return removed
