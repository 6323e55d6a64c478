"""The foundations every other part builds on: the rig's parameters, its equations of motion
(defined once), the equilibria, the hardware's fixed facts (sample period, encoders), the
integrators and interpolants, native code for hot functions, errors and atomic file output."""
