"""The base station's configuration, security and database plumbing."""
