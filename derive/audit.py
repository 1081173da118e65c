"""Placeholder replaced below."""
def audit_module_text():
    return '"""GENERATED audit (pending)."""\nAUDIT = ()\n'
