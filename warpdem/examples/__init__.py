"""Runnable examples: python -m warpdem.examples NAME."""
