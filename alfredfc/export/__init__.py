"""``alfredfc export``: a build as Parquet + a dataset card, for Hugging Face ``datasets``, the Hub and pandas."""
