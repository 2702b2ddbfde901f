"""Ingest: vendor CAN frames and recordings into speed samples and vibration blocks."""
