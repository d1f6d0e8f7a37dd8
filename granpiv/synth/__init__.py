"""granpiv.synth (see docs/architecture.md)."""
