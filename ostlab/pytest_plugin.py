"""The ostlab pytest plugin (registered by entry point; the conformance options come later)."""
