"""Export: the scene as a standalone C program."""
