"""plumb tools: recordings, the demo and the accuracy benchmark."""
__version__ = "0.1.0"
