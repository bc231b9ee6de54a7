"""Inputs and checks shared by the fuzz tests (``tests/test_fuzz_*.py``)."""
