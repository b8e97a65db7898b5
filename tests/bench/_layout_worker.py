"""A stand-in trainer for the layout benchmark's test: imports nothing heavy, so spawning it is cheap.

It takes 0.3 s per iteration with one thread and 0.4 s with two (a run that scales badly), so two runs of
one thread beat one run of two: 2 runs x steps / 0.3 s against 1 x steps / 0.4 s.
"""

import time


def worker(task, envs, threads, iterations, seed, start, out):
    start.wait()
    t0 = time.perf_counter()
    time.sleep(iterations * (0.3 if threads == 1 else 0.4))
    out.put(time.perf_counter() - t0)


def dies(task, envs, threads, iterations, seed, start, out):
    raise SystemExit(3)
