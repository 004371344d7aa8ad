"""The live viewer role: its process shell (``process``) serves the fleet to Foxglove; what it
draws is ``dfcoa_net.viz.scene``."""
