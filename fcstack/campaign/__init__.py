"""Monte Carlo campaigns: dispersed draws of vehicle, sensor and disturbance parameters, flown vectorized.

``spec`` reads and validates a campaign file and turns draw i into its parameters (from (seed, i) only);
``engine`` flies a batch of draws with the vectorized plant and controller (``metrics`` grades them);
``folder`` is the output folder (inputs, one Parquet file per finished batch, tracks); ``runner``
spreads batches over Dask workers and streams the results into it; ``summary`` reads them back (figures
of merit, plots); ``rerun`` flies one draw through the scalar path with a flight log; ``bench`` measures
the engine's speed.
"""
