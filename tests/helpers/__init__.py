"""Helpers the tests share: imported by test modules only (never by conftest.py or the product)."""
