"""granpiv.image (see docs/architecture.md)."""
