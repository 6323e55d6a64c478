"""The tour: the verified trajectories, gains and 1 kHz schedule a catalogue is flown with
(`plan`), its flight on a simulated rig and its summary (`run`), and the same tour flown over a
link to a rig (`hil`)."""
