"""The command latency the controller was not told of, estimated from the arm's own response.

Why: the controller predicts its estimate over the one-sample computation delay it knows of
(rdip.feedback.controller). A drive or bus that adds latency beyond it turns every command later
than the law assumes; from 13 ms on, transitions into and out of EP3 go unstable (the
robustness benchmark's delay axis, docs/reference/robustness.md). Told the latency, the same gains fly
all 12 transitions with 20 ms (docs/reference/feedback.md#an-unknown-latency). The arm tells it: its
acceleration is the command (theta_ddot = u), whatever the pendulums' parameters, so the rate
change the theta encoder shows over DRIVE_WINDOW samples matches the sum of the commands applied
L samples late only for the true L (the supervisor's drive check, `ArmMonitor.rate_change`).

The estimate: for every L in 0 .. n_max, an exponentially forgotten sum of the squared mismatch,

    S_L <- LATENCY_FORGET S_L + (measured - commanded(L))^2   (every sample, once drive_ready)

and the estimate moves to the L of the least S_L only when that is below LATENCY_SWITCH x the
S of the current estimate and below it by more than LATENCY_EVIDENCE (hysteresis: a plateau of
near-equal scores, as at rest, leaves it where it is, and so do the first few samples of motion
after a hold, where every score is near zero). The drive's first-order lag (3 ms on the rig) delays the rate change as a latency
of about its time constant would, so on the rig the estimate settles near 3 samples with no
added latency, and the prediction over it leads the lag too.

Plain Python floats in a fixed order: the compiled controller (rdip_controller.c) does the same
operations in the same order, so both give the same estimate bit for bit.
"""

from __future__ import annotations

from rdip.feedback.supervisor import DRIVE_LATENCY, ArmMonitor

LATENCY_FORGET = 0.995  # per sample: the scores remember ~200 ms
LATENCY_SWITCH = 0.5  # move only to a latency whose score is below half the current one's ...
# ... and below it by more than this [(rad/s)^2]: ~3 x the score the theta encoder's
# quantisation alone builds (the rate change's noise std ~0.009 rad/s, squared and summed over
# the forgetting's 1 / (1 - 0.995) = 200 samples: 0.016), so that the first samples of motion
# after a hold (all scores near 0) do not move the estimate
LATENCY_EVIDENCE = 0.05
MAX_LATENCY = DRIVE_LATENCY  # samples: the arm monitor keeps the windows of this many


class LatencyEstimate:
    """The latency estimate [samples beyond the known delay], 0 .. n_max (<= MAX_LATENCY)."""

    def __init__(self, n_max: int):
        if not 1 <= n_max <= MAX_LATENCY:
            raise ValueError(f"n_max: expected 1 .. {MAX_LATENCY} samples, got {n_max}")
        self.n_max = n_max
        self.scores = [0.0] * (n_max + 1)
        self.samples = 0

    def update(self, arm: ArmMonitor) -> int:
        """One sample's update from the arm monitor (after its `observe` of this sample); the
        estimate."""
        if not arm.drive_ready:
            return self.samples
        s = self.scores
        best = 0
        for lat in range(self.n_max + 1):
            got, asked = arm.rate_change(lat)
            e = got - asked
            s[lat] = LATENCY_FORGET * s[lat] + e * e
            if s[lat] < s[best]:
                best = lat
        cur = s[self.samples]
        if s[best] < LATENCY_SWITCH * cur and cur - s[best] > LATENCY_EVIDENCE:
            self.samples = best
        return self.samples
