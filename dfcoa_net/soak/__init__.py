"""Soak tests (docs/design.md section 12): patrols for hours, chaos, the soak directory."""
