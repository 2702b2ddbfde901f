"""Campaign history: the run catalog (SQLite/PostgreSQL), many-bag replay, trends."""
