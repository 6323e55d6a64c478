"""The 1 kHz closed loop: measure, control, actuate, log (`loop`, the Python reference), the
same loop in one native call (`compiled`), and the check of numpy's summation order that the
compiled loop's fallback emulates (`kernel_order`)."""
