"""Integration: simulate (one front end), its back ends (exact, adiabatic + C kernels), many runs."""
