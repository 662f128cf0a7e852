"""Benchmark of `import shelfpick`: Planner.plan from Python against the C++ planner's own time.

For each 6-box pile (generator seeds 5000.., as shelfpick_bench_plan), the depth image is planned
`repeats` times; each call's wall time in Python (numpy in, dict out: the conversions, the JSON
and the GIL included) is set against the plan's own `timing_ms.total`, which the C++ planner
measures around the same plan inside the call. Overhead = Python wall / C++ total - 1.

Usage: PYTHONPATH=build/python /usr/bin/python3 bench/bench_python.py [scenes (10)] [repeats (5)]
       [precision (auto)]
"""
import statistics
import sys
import time

import shelfpick


def main():
    scenes = int(sys.argv[1]) if len(sys.argv) > 1 else 10
    repeats = int(sys.argv[2]) if len(sys.argv) > 2 else 5
    precision = sys.argv[3] if len(sys.argv) > 3 else "auto"
    t0 = time.perf_counter()
    planner = shelfpick.Planner(precision=precision)
    print("model %s, %s; loading and warm-up %.0f ms" % (
        planner.info["model"], planner.info["precision_reason"], 1000 * (time.perf_counter() - t0)))
    inputs = []
    for i in range(scenes):
        obs = shelfpick.render(shelfpick.make_pile(seed=5000 + i, num_objects=6))
        inputs.append((obs["depth"], obs["camera"]))
    py_ms, cpp_ms = [], []
    for depth, camera in inputs:
        for _ in range(repeats):
            t = time.perf_counter()
            plan = planner.plan(depth, camera)
            py_ms.append(1000 * (time.perf_counter() - t))
            cpp_ms.append(plan["timing_ms"]["total"])
    over = [p / c - 1 for p, c in zip(py_ms, cpp_ms)]
    print("%d plans (%d piles x %d)" % (len(py_ms), scenes, repeats))
    print("Python call  median %.1f ms, mean %.1f ms" % (statistics.median(py_ms),
                                                          statistics.mean(py_ms)))
    print("C++ plan     median %.1f ms, mean %.1f ms" % (statistics.median(cpp_ms),
                                                          statistics.mean(cpp_ms)))
    print("overhead     median %.1f %%, mean %.1f %% (Python wall / C++ total - 1), "
          "mean %.2f ms per call" % (100 * statistics.median(over), 100 * statistics.mean(over),
                                     statistics.mean(p - c for p, c in zip(py_ms, cpp_ms))))


if __name__ == "__main__":
    main()
