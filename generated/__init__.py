"""axbeam.generated: committed generated models, one folder per model key."""
