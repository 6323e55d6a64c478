"""Feedback around the feedforward: LQ hold at each equilibrium, time-varying LQ tracking along
each transition, the Kalman estimator on the encoder angles, the tour's precomputed 1 kHz phase
tables (the schedule) and the controller that only indexes them."""
