"""dfcoa-net: DFCOA formation control over Zenoh."""
__version__ = "0.1.0"
