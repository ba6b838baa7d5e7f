#!/usr/bin/env python3
"""Parse a LAMMPS log from an input written by make_input.py and print one line

  engine=lammps case=main N=4000 procs=2 threads_per_proc=1 steps=20000 loop_s=...
  particle_steps_per_s=... real_time_factor=... pair_pct=... modify_pct=... neigh_builds=...
  dangerous_builds=... contained=yes

from "Loop time of T on P procs for S steps with N atoms" (particle-steps/s = N*S/T,
real-time factor = S*dt/T). It also checks that every grain ended inside the cell: side walls
and the piston planes at the end of the run (from the SGCHECK line), with a tolerance of
R/5 for overlap. Exit status 0: fine; 2: the log lacks a line it needs (run failed?); 3: the
grains left the cell or the atom count changed.

usage: parse_log.py LOG [--expect-procs P]
"""
import argparse
import re
import sys

LOOP = re.compile(r"^Loop time of (\S+) on (\d+) procs for (\d+) steps with (\d+) atoms")
CPU = re.compile(r"with (\d+) MPI tasks x (\d+) OpenMP threads")
SECTION = re.compile(r"^(Pair|Neigh|Comm|Output|Modify|Other)\s*\|.*\|\s*([0-9.]+)\s*$")


def fail(code, msg):
    print(f"parse_log: {msg}", file=sys.stderr)
    sys.exit(code)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("log")
    ap.add_argument("--expect-procs", type=int, default=None)
    a = ap.parse_args()
    try:
        lines = open(a.log, errors="replace").read().splitlines()
    except OSError as e:
        fail(2, f"cannot read {a.log}: {e}")

    for ln in lines:
        if ln.startswith("ERROR"):
            fail(2, f"{a.log}: LAMMPS reported: {ln}")

    loop = None
    header = None
    rows = []
    in_thermo = False
    check = {}
    pct = {}
    threads = 1
    builds = dangerous = None
    for ln in lines:
        m = LOOP.match(ln)
        if m:
            loop = (float(m.group(1)), int(m.group(2)), int(m.group(3)), int(m.group(4)))
            in_thermo = False
            continue
        if ln.startswith("Step ") or ln.strip().startswith("Step "):
            header = ln.split()
            rows = []
            in_thermo = True
            continue
        if in_thermo:
            parts = ln.split()
            if header and len(parts) == len(header):
                try:
                    rows.append([float(x) for x in parts])
                except ValueError:
                    pass
            continue
        m = CPU.search(ln)
        if m:
            threads = int(m.group(2))
        m = SECTION.match(ln)
        if m:
            pct[m.group(1).lower()] = float(m.group(2))
        if ln.startswith("Neighbor list builds"):
            builds = int(ln.split("=")[1])
        if ln.startswith("Dangerous builds"):
            dangerous = int(ln.split("=")[1])
        if ln.startswith("SGCHECK "):
            check = dict(kv.split("=", 1) for kv in ln.split()[1:])

    if loop is None:
        fail(2, f"{a.log}: no 'Loop time of ...' line: the LAMMPS run did not finish")
    if not check:
        fail(2, f"{a.log}: no SGCHECK line: input not from make_input.py, or LAMMPS stopped after the run")
    if not rows or header is None:
        fail(2, f"{a.log}: no thermo rows")
    t, procs, steps, natoms = loop
    if a.expect_procs is not None and procs != a.expect_procs:
        fail(2, f"{a.log}: ran on {procs} procs, expected {a.expect_procs}")
    if t <= 0:
        fail(2, f"{a.log}: loop time {t} s is not positive")

    col = {h: i for i, h in enumerate(header)}
    last = rows[-1]
    R = float(check["radius"])
    tol = R / 5.0
    n_expect = int(check["n"])
    problems = []
    if int(last[col["Atoms"]]) != n_expect or natoms != n_expect:
        problems.append(f"atom count {int(last[col['Atoms']])} (loop line {natoms}) != {n_expect}")
    hx, hy = float(check["hx"]), float(check["hy"])
    zb, zt = float(check["zb_end"]), float(check["zt_end"])
    bounds = [("c_lo[1]", -hx + R - tol, ">"), ("c_hi[1]", hx - R + tol, "<"),
              ("c_lo[2]", -hy + R - tol, ">"), ("c_hi[2]", hy - R + tol, "<"),
              ("c_lo[3]", zb + R - tol, ">"), ("c_hi[3]", zt - R + tol, "<")]
    for name, lim, op in bounds:
        v = last[col[name]]
        if (op == ">" and v < lim) or (op == "<" and v > lim):
            problems.append(f"{name}={v:.6g} beyond {lim:.6g}")
    dt = float(check["dt"])
    out = (f"engine=lammps case=main N={natoms} procs={procs} threads_per_proc={threads} steps={steps} "
           f"loop_s={t:.6g} particle_steps_per_s={natoms * steps / t:.4g} "
           f"real_time_factor={steps * dt / t:.4g} pair_pct={pct.get('pair', float('nan')):.1f} "
           f"modify_pct={pct.get('modify', float('nan')):.1f} neigh_pct={pct.get('neigh', float('nan')):.1f} "
           f"comm_pct={pct.get('comm', float('nan')):.1f} neigh_builds={builds} dangerous_builds={dangerous} "
           f"contained={'no' if problems else 'yes'}")
    print(out)
    if dangerous:
        print(f"parse_log: warning: {dangerous} dangerous neighbour-list builds in {a.log}", file=sys.stderr)
    if problems:
        fail(3, f"{a.log}: grains left the cell: " + "; ".join(problems))


if __name__ == "__main__":
    main()
