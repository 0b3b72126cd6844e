"""The tick: the controller's pipeline, its commit and ledger, the graded fallback, strict
priority levels, stall detection and the tick's result."""
