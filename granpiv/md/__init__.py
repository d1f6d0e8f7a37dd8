"""granpiv.md (see docs/architecture.md)."""
