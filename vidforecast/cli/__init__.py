"""The command line (typer): each command a thin wrapper over its stage."""
