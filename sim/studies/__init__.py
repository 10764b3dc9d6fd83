"""Studies built on runs: sweeps and maps, the thesis report, identification, the tyre rig,
the benchmark."""
