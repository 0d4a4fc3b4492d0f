"""Optimal control: the force-driven model's transcription (ocp) and `axbeam optimize`."""
