"""Generators of test data with their ground truth (hand-held demonstrations, ArduCopter-like flight logs) and
quality scores against that truth: for tests, benchmarks and missions/make_*.py; product code never imports it."""
