"""One UGV per OS process: its pure pipeline (``core``), the pairing of sensors with the VL
state (``pairing``), its checkpoint (``checkpoint``) and its process shell (``process``)."""
