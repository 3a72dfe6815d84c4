# Dask configuration for the `dask worker` processes of a cluster that runs `vps_analysis batch`
# (the batch's own LocalCluster uses the same, vps_analysis/batch/runner.py WORKER_DASK_CONFIG;
# test/batch/test_batch.py holds the two equal). Use: DASK_CONFIG=config/dask_workers.yaml dask worker ...
distributed:
  worker:
    profile:
      # the statistical profiler samples the task's stack every 10 ms: CPU and GIL taken from
      # the Python-heavy analyses (the dashboard's profile page stays empty)
      enabled: false
  nanny:
    pre-spawn-environ:
      # Dask's default (65536) turns off glibc's dynamic mmap threshold: every array above
      # 128 kB becomes a fresh mmap, +19 % CPU on a gap task; null leaves glibc's default
      MALLOC_TRIM_THRESHOLD_: null
