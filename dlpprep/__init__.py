"""dlpprep: porous TPMS scaffolds sliced directly into DLP printer jobs."""

__version__ = "0.1.0"
