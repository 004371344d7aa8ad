"""The networked system (docs/design.md sections 1-3): wire messages and their codec
(``messages``, ``validate``), Zenoh key expressions and sessions."""
