"""Offline: post-test replay of a recording against the model, and its report."""
