"""Reproductions of the two papers and their experiments (orchestration only)."""
