"""floverse-lite: a teaching and reproduction kit for FloVerse (CVPR 2026)."""
__version__ = "0.1.0"
