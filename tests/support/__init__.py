"""Test-support code shared by the tests and the benchmarks (no tests here)."""
