"""Chains the stages for one video (filled in by the analyze work)."""
