"""The `agbot` command line: one entry point for the whole system."""
