"""Outputs: columns, the output-folder rule, writers and plots; root loads; the shape along the beam."""
