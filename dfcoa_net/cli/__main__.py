"""``python -m dfcoa_net.cli``: how the supervisor starts each process of a fleet."""

from dfcoa_net.cli import main

main()
