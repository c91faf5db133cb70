"""Simulation: the human + exoskeleton MuJoCo model (`exojax.sim.model`) and the environment.

Nothing is imported here, so `import exojax.sim.<module>` stays cheap.
"""
