"""Thin typer commands, one per pipeline stage; all logic lives in ``pipeline``."""
