"""Command-line interface (thin: parses, builds the API's dataclasses, calls the API)."""
