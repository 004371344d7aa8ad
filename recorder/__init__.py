"""The recorder role: its process shell (``process``); what it writes is ``dfcoa_net.rundir``."""
