"""The folders rdip writes for experiments, one module per folder kind with its reader and
writer: a run folder (`run`; its file names `layout`, its gain files `gains`, its log `log`), a
Monte Carlo study (`montecarlo`), a robustness benchmark (`robustness`), a study added beside a
run's files (`study_folder`), and the ablation and comparison of designs (`design_studies`)."""
