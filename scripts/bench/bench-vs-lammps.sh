#!/usr/bin/env bash
# Engine benchmark, sim_node vs LAMMPS, on the SpaceGrains main cell (project issue 2, item 4).
# See --help, and docs/decisions/0003-lammps-comparison.md for how the model maps onto LAMMPS.
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
repo="$(cd "$here/../.." && pwd)"
lmpdir="$here/lammps"

usage() {
  cat <<'EOF'
usage: scripts/bench/bench-vs-lammps.sh [--n 1000,4000] [--steps S] [--threads 1,2] [options]

Runs the same case (main SpaceGrains cell, set S: 30x30 mm, L=40 mm, pistons in phase
opposition A=5 mm f=10 Hz, R=0.5 mm bronze, eps=0.9, mu=0.2, no gravity, dt=dt_c/100) in
both engines, one after the other on this machine, and prints one table:

  N  cores  sim_node particle-steps/s  LAMMPS particle-steps/s  ratio (sim_node / LAMMPS)

Steps:
  1. installs the Debian package `lammps` if `lmp` is missing (apt-get, needs root or sudo);
  2. cargo run --release -p sim_node --no-default-features --bin bench -- --n N,.. --threads P,.. --steps S
       --export-lammps OUT/export      (warm-up of 1 s, cached by the bench; timed S steps;
       writes state_N<N>.data and params_N<N>.json per N);
  3. per N and per core count P: scripts/bench/lammps/make_input.py turns the params into a LAMMPS
     input (pair gran/hooke, fix wall/gran hooke, wiggle pistons, fix nve/sphere), LAMMPS runs
     S steps from the exported state on P MPI ranks (mpirun -np P), and
     scripts/bench/lammps/parse_log.py reads "Loop time of T on P procs for S steps with N atoms"
     (particle-steps/s = N*S/T) and checks every grain is still inside the cell.
     If this LAMMPS build has the OPENMP package, P OpenMP threads on one rank
     (-sf omp -pk omp P) are timed too and the faster of the two is used (column "via").

Options:
  --n LIST          grain counts, comma separated (default 1000,4000)
  --steps S         timed steps per case, both engines (default 20000)
  --threads LIST    core counts: sim_node threads and LAMMPS ranks (default 1,2)
  --out DIR         work/output folder (default target/bench-vs-lammps)
  --lammps-mode M   auto (default: MPI, plus OMP when built in), mpi, or omp
  --skin M          LAMMPS neighbour skin in m (default 1e-4, like sim_node's)
  --limit-damping   clip attractive grain-grain normal forces in LAMMPS (gran/hooke keyword);
                    leave off: sim_node does not clip F_n (engine/contact.rs), nor by default LAMMPS
  --synthetic       skip sim_node: random grains from scripts/bench/lammps/gen_state.py (LAMMPS
                    figures only; for when the Rust bench is not there)
  --warm-s T        with --synthetic: first drive the random state T s in LAMMPS (2 ranks)
                    and time from the warmed state (default 0 = time the random gas)
  --lmp PATH        LAMMPS binary (default: lmp on PATH)
  --bench-arg ARG   pass ARG on to the sim_node bench (repeatable), e.g. --bench-arg --cache=DIR
  -h, --help        this text

Exit status: 0 fine; 1 a step failed (the message says which); 2 bad arguments.
EOF
}

die() { echo "bench-vs-lammps: error: $*" >&2; exit 1; }
note() { echo "bench-vs-lammps: $*" >&2; }
# Warn when other work keeps the machine busy: it spoils the timings (MPI ranks suffer most).
busy_warned=0
check_idle() {
  local b
  b=$(python3 "$lmpdir/cpu_busy.py" 1 2>/dev/null || echo nan)
  if python3 -c "import sys;sys.exit(0 if float(sys.argv[1])>0.25 else 1)" "$b" 2>/dev/null; then
    note "warning: $b cores busy with other work before $1; its figures will be low"
    busy_warned=1
  fi
}

ns="1000,4000"; steps=20000; threads="1,2"; out="$repo/target/bench-vs-lammps"
mode="auto"; skin="1e-4"; synthetic=0; warm_s=0; lmp="lmp"; extra_in=(); bench_args=()
while [[ $# -gt 0 ]]; do
  case "$1" in
    --n) ns="${2:?--n needs a value}"; shift 2 ;;
    --steps) steps="${2:?--steps needs a value}"; shift 2 ;;
    --threads) threads="${2:?--threads needs a value}"; shift 2 ;;
    --out) out="${2:?--out needs a value}"; shift 2 ;;
    --lammps-mode) mode="${2:?--lammps-mode needs a value}"; shift 2 ;;
    --skin) skin="${2:?--skin needs a value}"; shift 2 ;;
    --limit-damping) extra_in+=(--limit-damping); shift ;;
    --synthetic) synthetic=1; shift ;;
    --warm-s) warm_s="${2:?--warm-s needs a value}"; shift 2 ;;
    --lmp) lmp="${2:?--lmp needs a value}"; shift 2 ;;
    --bench-arg) bench_args+=("${2:?--bench-arg needs a value}"); shift 2 ;;
    -h|--help) usage; exit 0 ;;
    *) echo "bench-vs-lammps: unknown argument '$1' (see --help)" >&2; exit 2 ;;
  esac
done
[[ "$ns" =~ ^[0-9]+(,[0-9]+)*$ ]] || { echo "bench-vs-lammps: --n wants e.g. 1000,4000" >&2; exit 2; }
[[ "$threads" =~ ^[0-9]+(,[0-9]+)*$ ]] || { echo "bench-vs-lammps: --threads wants e.g. 1,2" >&2; exit 2; }
[[ "$steps" =~ ^[1-9][0-9]*$ ]] || { echo "bench-vs-lammps: --steps wants a positive integer" >&2; exit 2; }
case "$mode" in auto|mpi|omp) ;; *) echo "bench-vs-lammps: --lammps-mode is auto, mpi or omp" >&2; exit 2 ;; esac
IFS=, read -r -a n_list <<<"$ns"
IFS=, read -r -a p_list <<<"$threads"

command -v python3 >/dev/null || die "python3 is needed (stdlib only)"

# --- 1. LAMMPS -------------------------------------------------------------------------------
if ! command -v "$lmp" >/dev/null 2>&1; then
  [[ "$lmp" == "lmp" ]] || die "LAMMPS binary '$lmp' not found"
  note "lmp not found: installing the Debian package lammps"
  if [[ $(id -u) -eq 0 ]]; then sudo=""; elif command -v sudo >/dev/null; then sudo="sudo"; else
    die "lmp is missing and I am not root (no sudo): apt-get install lammps by hand"; fi
  $sudo apt-get update -q >&2 || die "apt-get update failed"
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -q lammps >&2 || die "apt-get install lammps failed"
  command -v lmp >/dev/null || die "lammps installed but lmp is still not on PATH"
fi
lmp_help="$("$lmp" -h 2>/dev/null || true)"
lmp_version="$(sed -n 's/^Large-scale Atomic\/Molecular Massively Parallel Simulator - //p' <<<"$lmp_help" | head -1)"
for style in "gran/hooke" "wall/gran" "nve/sphere"; do
  grep -qw -- "$style" <<<"$lmp_help" || die "this LAMMPS ($lmp) lacks the style $style (GRANULAR package)"
done
has_omp=0
sed -n '/^Installed packages:/,/^List of individual/p' <<<"$lmp_help" | grep -qw OPENMP && has_omp=1
has_mpirun=0; command -v mpirun >/dev/null && has_mpirun=1
modes=()
case "$mode" in
  mpi) modes=(mpi) ;;
  omp) [[ $has_omp == 1 ]] || die "--lammps-mode omp: this LAMMPS has no OPENMP package (Debian's doesn't)"; modes=(omp) ;;
  auto) modes=(mpi); [[ $has_omp == 1 ]] && modes+=(omp) ;;
esac
if [[ $has_mpirun == 0 ]]; then
  for p in "${p_list[@]}"; do [[ $p == 1 ]] || [[ " ${modes[*]} " == *" omp "* ]] ||
    die "mpirun not found: cannot run LAMMPS on $p ranks (apt-get install openmpi-bin)"; done
fi
mpi_flags=(--oversubscribe)
[[ $(id -u) -eq 0 ]] && mpi_flags+=(--allow-run-as-root)

mkdir -p "$out/lammps"
export_dir="$out/export"
clear_export() {   # drop stale exports from an earlier run, nothing else
  mkdir -p "$export_dir"
  local n; for n in "${n_list[@]}"; do rm -f "$export_dir/state_N$n.data" "$export_dir/params_N$n.json"; done
}

# --- 2. sim_node (or a synthetic state) -------------------------------------------------------
declare -A sim_pps=()
if [[ $synthetic == 0 ]]; then
  command -v cargo >/dev/null || die "cargo not found"
  clear_export
  note "building sim_node bench (cargo build --release -p sim_node --no-default-features --bin bench: the engine alone, no transports)"
  (cd "$repo" && cargo build --release -q -p sim_node --no-default-features --bin bench) || die "cargo build of sim_node bench failed"
  check_idle "the sim_node bench"
  note "running sim_node bench (warm-up is cached by the bench; then --steps $steps timed)"
  if ! (cd "$repo" && cargo run --release -q -p sim_node --no-default-features --bin bench -- \
          --n "$ns" --threads "$threads" --steps "$steps" --export-lammps "$export_dir" ${bench_args[@]+"${bench_args[@]}"}) \
          >"$out/sim_node.txt"; then
    die "sim_node bench failed (stdout in $out/sim_node.txt)"
  fi
  while read -r line; do
    [[ "$line" == engine=sim_node* ]] || continue
    n=""; p=""; pps=""
    for kv in $line; do
      case "$kv" in N=*) n="${kv#N=}" ;; threads=*) p="${kv#threads=}" ;; particle_steps_per_s=*) pps="${kv#*=}" ;; esac
    done
    [[ -n "$n" && -n "$p" && -n "$pps" ]] && sim_pps["$n,$p"]="$pps"
  done <"$out/sim_node.txt"
  for n in "${n_list[@]}"; do
    for p in "${p_list[@]}"; do
      [[ -n "${sim_pps[$n,$p]:-}" ]] || die "sim_node bench printed no 'engine=sim_node ... N=$n threads=$p ... particle_steps_per_s=' line (see $out/sim_node.txt)"
    done
    [[ -s "$export_dir/state_N$n.data" ]] || die "sim_node bench did not write $export_dir/state_N$n.data"
    [[ -s "$export_dir/params_N$n.json" ]] || die "sim_node bench did not write $export_dir/params_N$n.json"
  done
else
  clear_export
  note "--synthetic: random grains from gen_state.py, sim_node not run"
  python3 "$lmpdir/gen_state.py" --n "$ns" --steps "$steps" --out "$export_dir" >&2 || die "gen_state.py failed"
  if [[ "$warm_s" != 0 ]]; then
    wp=2; [[ $has_mpirun == 1 ]] || wp=1
    for n in "${n_list[@]}"; do
      wsteps=$(python3 -c "import json,sys;p=json.load(open(sys.argv[1]));print(max(1,round(float(sys.argv[2])/p['dt_s'])))" \
               "$export_dir/params_N$n.json" "$warm_s")
      note "warming N=$n for $warm_s s ($wsteps steps) in LAMMPS on $wp ranks"
      python3 "$lmpdir/make_input.py" "$export_dir/params_N$n.json" "$export_dir/state_N$n.data" \
        "$out/lammps/warm_N$n.in" --steps "$wsteps" --skin "$skin" ${extra_in[@]+"${extra_in[@]}"} \
        --write-data "$export_dir/warm_N$n.data" || die "make_input.py failed (warm-up N=$n)"
      if [[ $wp == 1 ]]; then run=("$lmp"); else run=(mpirun -np 2 "${mpi_flags[@]}" "$lmp"); fi
      OMP_NUM_THREADS=1 "${run[@]}" -in "$out/lammps/warm_N$n.in" -log "$out/lammps/warm_N$n.log" -screen none \
        || die "LAMMPS warm-up failed for N=$n (log $out/lammps/warm_N$n.log)"
      python3 "$lmpdir/parse_log.py" "$out/lammps/warm_N$n.log" >&2 || die "warm-up of N=$n: check failed"
      mv "$export_dir/warm_N$n.data" "$export_dir/state_N$n.data"
      python3 - "$export_dir/params_N$n.json" "$wsteps" <<'PY' || die "could not update t0 in params"
import json, sys
path, w = sys.argv[1], int(sys.argv[2])
p = json.load(open(path)); p["t0_s"] = p["t0_s"] + w * p["dt_s"]; p["warmed_in_lammps_steps"] = w
json.dump(p, open(path, "w"), indent=1)
PY
    done
  fi
fi

# --- 3. LAMMPS runs ---------------------------------------------------------------------------
declare -A lmp_pps=() lmp_via=()
details=()
for n in "${n_list[@]}"; do
  params="$export_dir/params_N$n.json"; data="$export_dir/state_N$n.data"
  psteps=$(python3 -c "import json,sys;print(json.load(open(sys.argv[1])).get('steps',''))" "$params") \
    || die "cannot read $params"
  [[ "$psteps" == "$steps" ]] || note "warning: $params says steps=$psteps; LAMMPS runs --steps $steps like sim_node"
  inp="$out/lammps/bench_N$n.in"
  python3 "$lmpdir/make_input.py" "$params" "$data" "$inp" --steps "$steps" --skin "$skin" \
    ${extra_in[@]+"${extra_in[@]}"} || die "make_input.py failed for N=$n"
  for p in "${p_list[@]}"; do
    for m in "${modes[@]}"; do
      log="$out/lammps/log_N${n}_P${p}_$m.lammps"
      if [[ $m == mpi ]]; then
        if [[ $has_mpirun == 1 ]]; then run=(mpirun -np "$p" "${mpi_flags[@]}" "$lmp"); else run=("$lmp"); fi
        envs=(OMP_NUM_THREADS=1)
      else
        run=("$lmp" -sf omp -pk omp "$p"); envs=(OMP_NUM_THREADS="$p")
      fi
      check_idle "LAMMPS N=$n cores=$p"
      note "LAMMPS N=$n cores=$p via $m: ${run[*]} -in $inp"
      env "${envs[@]}" "${run[@]}" -in "$inp" -log "$log" -screen none >"$log.stdout" 2>&1 \
        || die "LAMMPS failed for N=$n cores=$p ($m): see $log and $log.stdout"
      res=$(python3 "$lmpdir/parse_log.py" "$log") || die "LAMMPS result for N=$n cores=$p ($m) rejected (log $log)"
      details+=("$res via=$m")
      pps=$(sed -n 's/.*particle_steps_per_s=\([^ ]*\).*/\1/p' <<<"$res")
      if [[ -z "${lmp_pps[$n,$p]:-}" ]] || python3 -c "import sys;sys.exit(0 if float(sys.argv[1])>float(sys.argv[2]) else 1)" "$pps" "${lmp_pps[$n,$p]}"; then
        lmp_pps["$n,$p"]="$pps"; lmp_via["$n,$p"]="$m"
      fi
    done
  done
done

# --- 4. report --------------------------------------------------------------------------------
echo "# bench-vs-lammps: host $(hostname), $(nproc) cores, $(date -u +%Y-%m-%dT%H:%M:%SZ)"
echo "# LAMMPS $lmp_version ($lmp), steps=$steps, skin=$skin m, state: $([[ $synthetic == 1 ]] && echo "synthetic (warm ${warm_s} s in LAMMPS)" || echo "sim_node export")"
[[ $synthetic == 0 ]] && grep '^engine=sim_node' "$out/sim_node.txt" || true
for d in "${details[@]}"; do echo "$d"; done
[[ $busy_warned == 1 ]] && echo "# WARNING: other work was running on this machine during the runs; figures are suspect"
printf '%-6s %-5s %-22s %-22s %-8s %s\n' N cores sim_node_pstep_per_s lammps_pstep_per_s ratio via
for n in "${n_list[@]}"; do
  for p in "${p_list[@]}"; do
    s="${sim_pps[$n,$p]:--}"; l="${lmp_pps[$n,$p]}"
    if [[ "$s" == "-" ]]; then r="-"; else r=$(python3 -c "import sys;print(f'{float(sys.argv[1])/float(sys.argv[2]):.3g}')" "$s" "$l"); fi
    printf '%-6s %-5s %-22s %-22s %-8s %s\n' "$n" "$p" "$s" "$l" "$r" "lammps-${lmp_via[$n,$p]}"
  done
done
