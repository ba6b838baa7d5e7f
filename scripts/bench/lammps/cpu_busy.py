#!/usr/bin/env python3
"""Print how many cores were busy (not idle/iowait) over a short sample of /proc/stat.

bench-vs-lammps.sh calls it before each timed run: other work on the machine spoils the
figures, and MPI ranks that busy-poll (LAMMPS on P = all cores) suffer most from it.
usage: cpu_busy.py [SECONDS]   (default 1.0). Linux only; prints 'nan' elsewhere.
"""
import os
import sys
import time


def snap():
    with open("/proc/stat") as fh:
        v = [int(x) for x in fh.readline().split()[1:]]
    return sum(v) - v[3] - v[4], sum(v)


def main():
    dt = float(sys.argv[1]) if len(sys.argv) > 1 else 1.0
    try:
        b0, t0 = snap()
        time.sleep(dt)
        b1, t1 = snap()
    except (OSError, IndexError, ValueError):
        print("nan")
        return
    print(f"{(b1 - b0) / max(1, t1 - t0) * (os.cpu_count() or 1):.2f}")


if __name__ == "__main__":
    main()
