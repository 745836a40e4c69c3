"""The shipped station profiles and the DBC (data, read through importlib.resources)."""
