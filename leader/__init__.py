"""The virtual leader: its pure core (``core``) and its process shell (``process``)."""
