"""mrbt-jax: masking reward behavior trees compiled to JAX."""

__version__ = "0.1.0"
