#!/usr/bin/env python3
"""Synthetic stand-in for `bench --export-lammps`: writes DIR/state_N<n>.data and
DIR/params_N<n>.json for the main SpaceGrains cell (PHYSICS.md §2.3, set S).

Grains are placed at random, non-overlapping positions between the pistons (at piston phase 0)
with Gaussian velocities (sigma --vsigma per component), zero spin. This is NOT a warmed-up
state: it only exists so the LAMMPS side can be exercised before (or without) the Rust bench.
k_t has no value in the thesis (PHYSICS.md A3); this uses sim_node's default
k_t = (20/7) m_eff/dt_c, and the closed-form nu (sim_node calibrates nu; at eps = 0.9 with its
velocity-Verlet scheme the two differ by well under 1 %). Stdlib only.

usage: gen_state.py --n 1000,4000 --steps 5000 --out DIR [--seed 1] [--vsigma 0.15]
"""
import argparse
import json
import math
import os
import random


def params(n, steps):
    R, rho, A, f, L, eps, mu = 0.5e-3, 8000.0, 5e-3, 10.0, 40e-3, 0.9, 0.2
    m = 4.0 / 3.0 * math.pi * R ** 3 * rho
    mij = m / 2.0
    w = 2.0 * math.pi * f
    kn = mij * (2.0 * A * w) ** 2 * (100.0 / R) ** 2          # PHYSICS §1.3 rule 1
    le = math.log(eps)
    root = math.sqrt(math.pi ** 2 + le ** 2)
    nu = lambda meff: -2.0 * le * math.sqrt(meff * kn) / root  # noqa: E731
    dtc_of = lambda meff: math.sqrt(meff / kn) * root         # noqa: E731
    dtc = dtc_of(mij)
    dt = dtc / 100.0
    # sim_node's default (engine/contact.rs, A3): k_t = (20/7) m_eff / dt_c(m_eff)
    kt = lambda meff: 20.0 / 7.0 * meff / dtc_of(meff)         # noqa: E731
    return {
        "n": n, "dt_s": dt, "steps": steps,
        "k_n_n_per_m": kn,
        "nu_grain_grain_kg_per_s": nu(mij), "nu_grain_wall_kg_per_s": nu(m),
        "k_t_grain_grain_kg_per_s": kt(mij), "k_t_grain_wall_kg_per_s": kt(m),
        "mu": mu, "radius_m": R, "density_kg_m3": rho,
        "half_width_x_m": 15e-3, "half_width_y_m": 15e-3,
        "z_bottom_rest_m": -L / 2, "z_top_rest_m": L / 2,
        "amplitude_bottom_m": A, "amplitude_top_m": -A,   # z = rest + a sin(w t + phase)
        "frequency_hz": f, "phase_bottom_rad": 0.0, "phase_top_rad": 0.0,
        "t0_s": 0.0,
        "synthetic": True,
    }


def place(n, p, rng):
    R = p["radius_m"]
    gap = 1.02 * 2 * R
    lo = [-p["half_width_x_m"] + R, -p["half_width_y_m"] + R, p["z_bottom_rest_m"] + R]
    hi = [p["half_width_x_m"] - R, p["half_width_y_m"] - R, p["z_top_rest_m"] - R]
    cell = gap
    grid = {}
    pts = []
    tries = 0
    while len(pts) < n:
        tries += 1
        if tries > 200 * n:
            raise SystemExit(f"gen_state: could not place {n} grains")
        q = [rng.uniform(lo[k], hi[k]) for k in range(3)]
        key = tuple(int(math.floor(q[k] / cell)) for k in range(3))
        ok = True
        for dx in (-1, 0, 1):
            for dy in (-1, 0, 1):
                for dz in (-1, 0, 1):
                    for o in grid.get((key[0] + dx, key[1] + dy, key[2] + dz), ()):
                        if sum((q[k] - o[k]) ** 2 for k in range(3)) < gap * gap:
                            ok = False
                            break
                    if not ok:
                        break
                if not ok:
                    break
            if not ok:
                break
        if ok:
            grid.setdefault(key, []).append(q)
            pts.append(q)
    return pts


def write_data(path, pts, vel, p):
    d = 2 * p["radius_m"]
    with open(path, "w") as fh:
        fh.write(f"LAMMPS data file: synthetic SpaceGrains main cell, N={len(pts)} (gen_state.py)\n\n")
        fh.write(f"{len(pts)} atoms\n1 atom types\n\n")
        fh.write(f"{-p['half_width_x_m']:.17g} {p['half_width_x_m']:.17g} xlo xhi\n")
        fh.write(f"{-p['half_width_y_m']:.17g} {p['half_width_y_m']:.17g} ylo yhi\n")
        fh.write("-0.030 0.030 zlo zhi\n\nAtoms # sphere\n\n")
        for i, q in enumerate(pts, 1):
            fh.write(f"{i} 1 {d:.17g} {p['density_kg_m3']:.17g} {q[0]:.17g} {q[1]:.17g} {q[2]:.17g}\n")
        fh.write("\nVelocities\n\n")
        for i, v in enumerate(vel, 1):
            fh.write(f"{i} {v[0]:.17g} {v[1]:.17g} {v[2]:.17g} 0 0 0\n")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", default="1000,4000")
    ap.add_argument("--steps", type=int, default=5000)
    ap.add_argument("--out", required=True)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--vsigma", type=float, default=0.15, help="m/s per velocity component")
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    for n in [int(s) for s in a.n.split(",") if s]:
        rng = random.Random(a.seed * 1000003 + n)
        p = params(n, a.steps)
        pts = place(n, p, rng)
        vel = [[rng.gauss(0.0, a.vsigma) for _ in range(3)] for _ in pts]
        write_data(os.path.join(a.out, f"state_N{n}.data"), pts, vel, p)
        with open(os.path.join(a.out, f"params_N{n}.json"), "w") as fh:
            json.dump(p, fh, indent=1)
        print(f"gen_state: wrote {a.out}/state_N{n}.data and params_N{n}.json")


if __name__ == "__main__":
    main()
