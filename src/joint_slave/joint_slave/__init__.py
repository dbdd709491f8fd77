"""Joint slave: per-joint drive-train model, PPD servo and gain design (pure cores + node)."""
