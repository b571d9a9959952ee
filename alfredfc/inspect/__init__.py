"""Looking at a finished ALFRED-fc output: statistics, pictures, re-splitting and validation."""
