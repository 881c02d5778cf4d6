"""dlpprep test suite."""
