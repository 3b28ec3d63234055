"""Readable outputs: Markdown reports and PNG figures (matplotlib is imported only here)."""
