"""Application layer: requests to the core and back; the CLI (REST app and jobs to come)."""
