"""The controller flying the simulated world in-process (no network): the paper's cases and their figures."""
