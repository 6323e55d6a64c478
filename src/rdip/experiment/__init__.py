"""Closed-loop experiments, by job: the 1 kHz loop (`flight`), the tour of a catalogue
(`tour`), studies over many flights (`studies`), the folders they are recorded in (`records`)
and the HTML report built from a run folder (`report`)."""
