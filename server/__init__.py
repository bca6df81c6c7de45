"""The dashboard side: command line, benchmark; the FastAPI + viser dashboard comes with issue 3."""
