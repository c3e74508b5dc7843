# Dask's settings for a sonarnav study's scheduler and workers (docs/studies.md: a study on a
# cluster). Start them with DASK_CONFIG=deploy/dask; the local cluster of `sonarnav study` uses
# the same (tools/studies/engine.py, CONFIG; a test holds the two equal).
distributed:
  worker:
    profile:
      enabled: false  # it samples the run's stack every 10 ms, under the interpreter's lock
  admin:
    tick:
      interval: 1s  # the event loop's own watch, every 20 ms by default
    system-monitor:
      interval: 5s
  scheduler:
    worker-saturation: 1.0  # a worker takes its next run when free, not one queued behind
  nanny:
    pre-spawn-environ:
      MALLOC_TRIM_THRESHOLD_: null  # set, it fixes glibc's mmap threshold: every large array mmapped afresh
