"""The dashboard side: the command line, the benchmark, the FastAPI + viser dashboard."""
