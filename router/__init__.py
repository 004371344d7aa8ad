"""The router role: this host's Zenoh router (``process``)."""
