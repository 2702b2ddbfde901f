"""Views: the Rerun dashboard."""
