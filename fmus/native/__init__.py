"""Native-host support for pythonfmu FMUs (see shim.py)."""
