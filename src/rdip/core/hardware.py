"""Fixed facts of the rig's hardware, shared by the controller design, every plant and
identification: the control period and the encoder resolutions.

A real rig reads its three encoders and writes the arm command once per `SAMPLE_PERIOD`; the
encoders count `ENCODER_CPR` counts per revolution (arm theta, pendulum 1 alpha, pendulum 2
beta), so an angle is known to `ENCODER_RESOLUTION` = 2 pi / CPR [rad].
"""

from __future__ import annotations

import numpy as np

SAMPLE_RATE = 1000.0  # Hz: the control rate
SAMPLE_PERIOD = 1 / SAMPLE_RATE  # s: the control period (1e-3 exactly as a float)
ENCODER_CPR = (20000, 8192, 4096)  # counts per revolution of (theta, alpha, beta)
ENCODER_RESOLUTION = np.array([2 * np.pi / c for c in ENCODER_CPR])  # rad per count, (3,)
