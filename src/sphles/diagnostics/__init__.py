"""Diagnostics of the paper (section 4-5; METHOD.md section 8)."""
