"""Monte Carlo campaigns: dispersed draws of vehicle, sensor and disturbance parameters, flown vectorized.

``spec`` reads and validates a campaign file and turns draw i into its parameters (from (seed, i) only);
``engine`` flies a batch of draws with the vectorized plant and controller; ``runner`` spreads batches
over Dask workers and streams the results to Parquet; ``summary`` reads them back; ``rerun`` flies one
draw through the scalar path with a flight log.
"""
