"""What the controller flies: the `Plant` protocol, the profiles that make a simulated rig
hardware-faithful, the built-in simulated rig and the MuJoCo rig (`rdip.rig.mujoco`)."""
