"""The hostile-input suite: malformed files, hostile values and mutated documents (issue 10)."""
