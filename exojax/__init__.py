"""exojax: end-to-end JAX training of exoskeleton gait controllers.

Importing the package is cheap on purpose (no jax import here), so the numpy-only
policy loader (`exojax.policy`) works on machines without jax.
"""

__version__ = "0.1.0"
