"""Code emitted by ``python -m derive``. Never edit by hand."""
