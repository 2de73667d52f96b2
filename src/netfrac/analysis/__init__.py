"""Analysis and pictures built on run results."""
