"""The Gymnasium environment and what it is measured with."""
