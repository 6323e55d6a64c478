"""Closed-loop experiments: the 1 kHz loop, the tour of a catalogue, Monte Carlo studies,
the run folder (its one reader and writer) and the HTML report built from it."""
