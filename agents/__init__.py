"""Agent process shells (one UGV per OS process)."""
