"""Diagnostics of the paper (section 4-5; docs/method.md section 8)."""
