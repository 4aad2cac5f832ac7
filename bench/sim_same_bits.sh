#!/usr/bin/env bash
# Do two rtmaster binaries simulate the same thing, bit for bit? For performance work on the model,
# the integrator, the in-process bus or the master's loop: every per-cycle trace (`sim --csv`: t,
# q_d, q, e, tau, m, s of every joint and control cycle, printed with Rust's shortest round-trip
# f64 format, so equal text means equal f64) and the `--json` table must be byte-identical.
#
#   bench/sim_same_bits.sh OLD_BINARY NEW_BINARY
#
# Cases: the default (paper, 24 s, ST-TDC and TDC), every controller in scenario upright, a
# transport delay with two gaps, and the gain law without its ceiling under delay (diverges).
# Exit status 0 only if every case matches. Writes under a temporary folder, removed at exit.
set -euo pipefail
old=$1
new=$2
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
"$old" config --print-default | sed 's/^gain_ceiling_kgm2 = .*/gain_ceiling_kgm2 = [0.0, 0.0, 0.0]/' >"$tmp/no-ceiling.toml"
cases=(
  "default|"
  "upright-all|--scenario upright --controller all --duration 6"
  "delay-gaps|--torque-delay-us 100 --inject-gap 1500:8 --inject-gap 4000:3 --duration 6"
  "no-ceiling-diverges|--config $tmp/no-ceiling.toml --torque-delay-us 250 --duration 15"
)
status=0
for c in "${cases[@]}"; do
  name=${c%%|*}
  read -r -a args <<<"${c#*|}"
  for who in old new; do
    bin=${!who}
    "$bin" sim --no-log "${args[@]}" --csv "$tmp/$name.$who.csv" --json |
      grep -v '"wall_s"' >"$tmp/$name.$who.json"
  done
  if cmp -s "$tmp/$name.old.csv" "$tmp/$name.new.csv" && cmp -s "$tmp/$name.old.json" "$tmp/$name.new.json"; then
    echo "same   $name ($(($(wc -l <"$tmp/$name.new.csv") - 1)) trace rows, $(sha256sum "$tmp/$name.new.csv" | cut -c1-16))"
  else
    echo "DIFFER $name"
    status=1
  fi
done
exit $status
