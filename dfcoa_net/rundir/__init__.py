"""What a run writes and reads back: the run directory's files, the MCAP recording, the
collector that turns messages into a ``Recording``, the report and the plots."""
