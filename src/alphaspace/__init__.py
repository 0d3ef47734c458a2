"""AlphaSpace: plan robot pick-and-place with a language model reading a scene as semantic tokens."""

__version__ = "0.1.0"
