"""Figures (feedforward, gains, tour, Monte Carlo), line-drawing animations and the comparison
of two runs. Nothing here needs MuJoCo; rendered animations use `rdip.rig.mujoco.render`."""
