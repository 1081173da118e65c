"""GENERATED audit (pending)."""
AUDIT = ()
