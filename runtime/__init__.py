"""axbeam.runtime: integrate generated models and write the outputs."""
