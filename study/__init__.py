"""Study files, sampling, running, Parquet datasets, maps, reports and the CLI."""
