"""Python client of the caldoe REST API (built on httpx and :mod:`schemas`)."""
