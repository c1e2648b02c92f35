"""The ``nf-pin`` command line: one module per sub-command."""
