"""Test tools for the printer link: a mock printer on a real pty, its fault model, tiny archives.

Nothing here is needed to talk to a real printer; :mod:`dlpprep.printer` never imports it.
"""
