"""The ALFRED-fc output format: its schema, its files and the readers and writers of both."""
