"""Orchestration of a fleet: the resolved run request, the supervisor that starts, watches and
stops the processes, the fault schedule and its executor, sweeps and live status."""
