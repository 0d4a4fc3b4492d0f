"""axbeam.derive: sympy derivation of T, V, D and the equations of motion, and code emission."""
