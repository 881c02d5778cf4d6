"""As printed: the dose model of a bottom-up DLP print, the streaming simulation of an archive,
print-through compensation and working-curve calibration (docs/as-printed.md)."""
