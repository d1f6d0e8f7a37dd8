"""granpiv.figures (see docs/architecture.md)."""
