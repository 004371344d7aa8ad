"""Bundled scenario files, maps and experiment sweeps (installed as package data)."""
