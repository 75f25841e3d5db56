"""The project's own tracks, installed as the data package ``lmrace._maps`` (README.md)."""
