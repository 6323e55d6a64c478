"""The folders rdip writes for experiments, one module per folder kind with its reader and
writer: a run folder (`run`, its files `run_files`), a Monte Carlo study (`montecarlo`) and a
robustness benchmark (`robustness`), and a study added beside a run's files (`study_folder`)."""
