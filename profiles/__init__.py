"""Bundled printer and resin profiles (data only); installed as ``dlpprep.bundled_profiles``."""
