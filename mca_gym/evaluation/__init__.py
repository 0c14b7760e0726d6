"""The evaluation layer: episode recording, per-episode metrics and their aggregation (the leaderboard builds on it)."""
