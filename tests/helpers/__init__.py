"""Helpers the tests share: imported by test modules and by conftest.py files (whose fixtures
call them), never by the product and never from a conftest."""
