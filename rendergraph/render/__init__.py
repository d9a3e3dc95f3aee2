"""render math: pure functions on arrays"""
