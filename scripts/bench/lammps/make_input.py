#!/usr/bin/env python3
"""Write a LAMMPS input for the SpaceGrains main-cell benchmark from the params JSON that
`bench --export-lammps DIR` (or gen_state.py) writes next to the data file.

usage: make_input.py PARAMS.json DATA_FILE OUT.in [--steps S] [--skin 1e-4]
                     [--top-convention auto|plus|minus] [--dump FILE] [--write-data FILE]
                     [--limit-damping]

Mapping (docs/decisions/0003-lammps-comparison.md has the reasoning):
  pair gran/hooke Kn Kt gamma_n gamma_t xmu dampflag with
    Kn      = k_n                          (same spring for grain-grain and grain-wall)
    Kt      = NULL                         (unused: gran/hooke keeps no shear history)
    gamma_n = nu_gg / m_ij,  m_ij = m/2    (LAMMPS multiplies gamma by the pair's meff)
    gamma_t = k_t_gg / m_ij                (F_t = min(xmu |F_n|, meff gamma_t |v_t|))
    dampflag = 1
  fix wall/gran hooke ... with meff = m (wall is infinitely massive):
    gamma_n_wall = nu_gw / m,  gamma_t_wall = k_t_gw / m
  Pistons: our z(t) = z_rest + a sin(w t + phi) (signed a). LAMMPS 'wiggle z a T' places the
  plane at lo + a - a cos(w tau), tau = (step - step_at_fix_creation) dt, with wall velocity
  a w sin(w tau). So lo = z_rest - a and tau0 = (w t0 + phi + pi/2)/w, realised with
  reset_timestep after the fixes are defined (each fix remembers its creation step).
Stdlib only.
"""
import argparse
import json
import math
import sys

REQUIRED = ["n", "dt_s", "steps", "k_n_n_per_m", "nu_grain_grain_kg_per_s", "nu_grain_wall_kg_per_s",
            "k_t_grain_grain_kg_per_s", "k_t_grain_wall_kg_per_s", "mu", "radius_m", "density_kg_m3",
            "half_width_x_m", "half_width_y_m", "z_bottom_rest_m", "z_top_rest_m", "amplitude_bottom_m",
            "amplitude_top_m", "frequency_hz", "phase_bottom_rad", "phase_top_rad", "t0_s"]

TWO_PI = 2.0 * math.pi


def r(x):
    """Shortest decimal that round-trips the double."""
    return repr(float(x))


def wrap(x):
    return x % TWO_PI


def piston_params(p, convention):
    """Return [(name, z_rest, a, theta0)] with z(t0 + s) = z_rest + a sin(theta0 + w s)."""
    w = TWO_PI * p["frequency_hz"]
    ab, at = p["amplitude_bottom_m"], p["amplitude_top_m"]
    pb, pt = p["phase_bottom_rad"], p["phase_top_rad"]
    notes = []
    if convention == "auto":
        same_phase = abs(math.remainder(pb - pt, TWO_PI)) < 1e-9
        if same_phase and ab * at > 0:
            convention = "minus"
            notes.append("params give both pistons the same signed amplitude and phase; reading the "
                         "top one as z_top = rest - a sin(...) (phase opposition, PHYSICS.md §2.3). "
                         "Pass --top-convention plus to override.")
        else:
            convention = "plus"
    if convention == "minus":
        at = -at
    tb = wrap(w * p["t0_s"] + pb)
    tt = wrap(w * p["t0_s"] + pt)
    # a sin(x + pi) = -a sin(x): a top piston half a period out of phase (sim_node writes
    # amplitude +A, phase pi) becomes amplitude -A at the bottom's phase, so one clock serves both.
    if abs(math.remainder(tt - tb - math.pi, TWO_PI)) < 1e-9:
        at, tt = -at, tb
    return [("bottom", p["z_bottom_rest_m"], ab, tb), ("top", p["z_top_rest_m"], at, tt)], notes, convention


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("params")
    ap.add_argument("data")
    ap.add_argument("out")
    ap.add_argument("--steps", type=int, default=None, help="default: params 'steps'")
    ap.add_argument("--skin", type=float, default=1.0e-4, help="neighbour skin, m (default 1e-4)")
    ap.add_argument("--top-convention", choices=["auto", "plus", "minus"], default="auto")
    ap.add_argument("--dump", default=None, help="write final positions to this file (after the timed run)")
    ap.add_argument("--limit-damping", action="store_true",
                    help="clamp attractive grain-grain normal forces to 0 (gran/hooke limit_damping); "
                         "fix wall/gran of LAMMPS 29Sep2021 has no such option")
    ap.add_argument("--write-data", default=None,
                    help="write the final state as a data file (used to warm a synthetic state)")
    a = ap.parse_args()

    with open(a.params) as fh:
        p = json.load(fh)
    missing = [k for k in REQUIRED if k not in p]
    if missing:
        sys.exit(f"make_input: {a.params} lacks keys: {', '.join(missing)}")
    steps = a.steps if a.steps is not None else int(p["steps"])
    if steps <= 0:
        sys.exit("make_input: steps must be > 0")

    R, rho, dt = p["radius_m"], p["density_kg_m3"], p["dt_s"]
    m = 4.0 / 3.0 * math.pi * R ** 3 * rho
    mij = m / 2.0
    kn = p["k_n_n_per_m"]
    gn, gt = p["nu_grain_grain_kg_per_s"] / mij, p["k_t_grain_grain_kg_per_s"] / mij
    gnw, gtw = p["nu_grain_wall_kg_per_s"] / m, p["k_t_grain_wall_kg_per_s"] / m
    mu = p["mu"]
    f = p["frequency_hz"]
    w = TWO_PI * f
    period = 1.0 / f
    hx, hy = p["half_width_x_m"], p["half_width_y_m"]

    pistons, notes, conv = piston_params(p, a.top_convention)
    for nte in notes:
        print(f"make_input: note: {nte}", file=sys.stderr)

    # steps since each fix's creation that put the LAMMPS wiggle at our phase theta0:
    # w tau = theta0 + pi/2 (mod 2 pi). Bottom fix is created at step 0, top fix at step K1,
    # then the clock is reset to K2:  tau_bottom = K2 dt, tau_top = (K2 - K1) dt.
    tau = [wrap(th + math.pi / 2.0) / w for (_, _, _, th) in pistons]
    k2 = int(round((tau[0] + period) / dt))          # + one period keeps K1 >= 0
    k1 = k2 - int(round(tau[1] / dt))
    if abs(math.remainder(tau[0] - tau[1], period)) < 0.5 * dt:
        k1 = 0
        k2 = int(round(tau[0] / dt))

    wall = f"wall/gran hooke {r(kn)} NULL {r(gnw)} {r(gtw)} {r(mu)} 1"
    (nb, zb, ab, _), (nt, zt, at, _) = pistons
    # a plane whose wiggle has signed amplitude a sits at lo + a - a cos: start value lo = z_rest - a.
    lines = [
        f"# SpaceGrains main cell benchmark, generated by scripts/bench/lammps/make_input.py from {a.params}",
        f"# N={p['n']} dt={dt:.6g} s steps={steps} t0={p['t0_s']} s top-convention={conv}",
        "units           si",
        "atom_style      sphere",
        "dimension       3",
        "boundary        f f f",
        "newton          on",
        "comm_modify     vel yes",
        f"read_data       {a.data}",
        f"variable        nexpect equal {int(p['n'])}",
        'if "$(atoms) != ${nexpect}" then "print \'ERROR: data file holds $(atoms) atoms, params say ${nexpect}\'" "quit 3"',
        "",
        f"pair_style      gran/hooke {r(kn)} NULL {r(gn)} {r(gt)} {r(mu)} 1"
        + (" limit_damping" if a.limit_damping else ""),
        "pair_coeff      * *",
        f"neighbor        {a.skin:.6g} bin",
        "neigh_modify    delay 0 every 1 check yes",
        f"timestep        {r(dt)}",
        "",
        "fix             integ all nve/sphere",
        f"fix             wx all {wall} xplane {r(-hx)} {r(hx)}",
        f"fix             wy all {wall} yplane {r(-hy)} {r(hy)}",
        f"# {nb} piston: z = {zb:.6g} + {ab:.6g} sin(theta0 + w s)",
        f"fix             pb all {wall} zplane {r(zb - ab)} NULL wiggle z {r(ab)} {r(period)}",
    ]
    if k1:
        lines.append(f"reset_timestep  {k1}")
    lines += [
        f"# {nt} piston: z = {zt:.6g} + {at:.6g} sin(theta0 + w s)",
        f"fix             pt all {wall} zplane NULL {r(zt - at)} wiggle z {r(at)} {r(period)}",
        f"reset_timestep  {k2}",
        "",
        "compute         lo all reduce min x y z",
        "compute         hi all reduce max x y z",
        "thermo_style    custom step atoms ke c_lo[1] c_hi[1] c_lo[2] c_hi[2] c_lo[3] c_hi[3]",
        "thermo_modify   lost error norm no format float %.10g",
        f"thermo          {steps}",
        f"run             {steps}",
    ]
    if a.dump:
        lines.append(f"write_dump      all custom {a.dump} id x y z vx vy vz")
    if a.write_data:
        lines.append(f"write_data      {a.write_data} nocoeff")
    # Expected piston planes at the end, for the parser's containment check.
    t_end = steps * dt
    zb_end = zb + ab * math.sin(pistons[0][3] + w * t_end)
    zt_end = zt + at * math.sin(pistons[1][3] + w * t_end)
    lines += [
        f"print           \"SGCHECK steps={steps} n={int(p['n'])} radius={R:.10g} hx={hx:.10g} hy={hy:.10g} "
        f"zb_end={zb_end:.10g} zt_end={zt_end:.10g} dt={dt:.10g}\"",
        "",
    ]
    with open(a.out, "w") as fh:
        fh.write("\n".join(lines))


if __name__ == "__main__":
    main()
