"""The system to integrate: coefficient tables over l, the compiled glue, the initial-state projection."""
