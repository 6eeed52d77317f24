"""Floor 0: what every layer may use and that knows no physics (input checks, the version)."""
