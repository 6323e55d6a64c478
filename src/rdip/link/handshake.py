"""The host's half of the handshake: HELLO until the rig answers with RIG_INFO, then both
verdicts (the rig's on the host's values, the host's on the rig's)."""

from __future__ import annotations

import time

from rdip.core.hardware import ENCODER_CPR, SAMPLE_PERIOD
from rdip.link import messages as m
from rdip.link.transport import Link, LinkError

HELLO_EVERY = 0.2  # s between HELLOs while the rig does not answer


class HandshakeError(LinkError):
    """The rig refused the host's HELLO, or the host refuses the rig (names the fields)."""


def host_hello(theta_limit: float, u_max: float, watchdog_ms: int) -> m.Hello:
    """The HELLO of this host: its sample period and CPRs (rdip.core.hardware) and the limits
    the tour needs of the rig [rad, rad/s^2]."""
    return m.Hello(
        period_us=int(round(SAMPLE_PERIOD * 1e6)),
        cpr=tuple(ENCODER_CPR),
        theta_limit=theta_limit,
        u_max=u_max,
        watchdog_ms=watchdog_ms,
    )


def _differences(hello: m.Hello, info: m.RigInfo) -> list[str]:
    out = []
    if info.version != hello.version:
        out.append(f"protocol version: the rig speaks {info.version}, the host {hello.version}")
    if info.period_us != hello.period_us:
        out.append(
            f"sample period: the rig samples every {info.period_us} us, the host expects "
            f"{hello.period_us} us"
        )
    if tuple(info.cpr) != tuple(hello.cpr):
        out.append(
            f"encoder CPR: the rig counts {tuple(info.cpr)} per revolution (theta, alpha, beta), "
            f"the host expects {tuple(hello.cpr)}"
        )
    if m.judge_hello(hello, info) & m.BAD_LIMITS:
        out.append(
            f"limits: the tour needs |theta| up to {hello.theta_limit:g} rad and |u| up to "
            f"{hello.u_max:g} rad/s^2; the rig allows {info.theta_limit:g} rad and "
            f"{info.u_max:g} rad/s^2"
        )
    return out


def handshake(link: Link, hello: m.Hello, timeout: float) -> m.RigInfo:
    """Send HELLO (again every HELLO_EVERY s) until RIG_INFO arrives; HandshakeError if either
    side refuses, LinkError if nothing answers within `timeout` [s]. Samples that arrive
    meanwhile (a rig still running from an earlier host) are ignored."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        link.send(hello)
        until = min(time.monotonic() + HELLO_EVERY, deadline)
        while (left := until - time.monotonic()) > 0:
            try:
                msg = link.recv(left)
            except m.FrameError:
                continue
            if isinstance(msg, m.RigInfo):
                problems = _differences(hello, msg)
                if msg.verdict and not problems:
                    problems = [f"the rig refused: {m.verdict_text(msg.verdict)}"]
                if problems:
                    raise HandshakeError(
                        f"{link.address}: handshake refused: " + "; ".join(problems)
                    )
                return msg
    raise LinkError(
        f"{link.address}: no answer to HELLO within {timeout:g} s (is the rig running and "
        "speaking rdip protocol version 1?)"
    )
