"""``python -m bench``: every benchmark, each printing its own table of medians."""

from bench import pipeline_bench

pipeline_bench.main()
try:
    from bench import lab_bench
except ImportError:  # the live-lab benchmark needs the server package
    pass
else:
    lab_bench.main()
