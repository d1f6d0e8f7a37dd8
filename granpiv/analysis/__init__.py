"""granpiv.analysis (see docs/architecture.md)."""
