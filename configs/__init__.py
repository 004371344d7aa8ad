"""Bundled scenario files and their figures (installed as package data ``dfcoa_net.configs``)."""
