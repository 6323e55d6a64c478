"""Closed-loop experiments: the 1 kHz loop, the 65 s tour of a catalogue, Monte Carlo studies,
the run folder (its one reader and writer) and the HTML report built from it."""
