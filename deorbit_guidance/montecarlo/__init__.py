"""Monte Carlo dispersion campaigns: one run (`run`), the Dask campaign (`campaign`), results
(`results`: Parquet rows, summary.md, plots). ROS-free; `deorbit montecarlo` is the CLI."""
