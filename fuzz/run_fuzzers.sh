#!/usr/bin/env bash
# Bounded libFuzzer run of every target in fuzz/: builds the seed corpora
# from the repository's files (data/, experiments/scenarios, fuzz/seeds) and
# a dictionary of the keys they use, then fuzzes each target for SECONDS.
# A finding (crash, sanitizer report, leak, timeout) fails the run and leaves
# its input in BUILD/fuzz-artifacts/; replay it with `BUILD/fuzz/TARGET FILE`.
#   usage: fuzz/run_fuzzers.sh BUILD_DIR [SECONDS per target, default 20]
set -euo pipefail
build=$(cd "$1" && pwd)
seconds=${2:-20}
src=$(cd "$(dirname "$0")/.." && pwd)
work=$build/fuzz-corpus
art=$build/fuzz-artifacts
mkdir -p "$work" "$art"

seed() {  # seed TARGET FILE [PREFIX-BYTE-OCTAL]
  local dir=$work/$1 name
  mkdir -p "$dir"
  name=$(basename "$2")
  if [ -n "${3:-}" ]; then { printf "\\$3"; cat "$2"; } >"$dir/seed_$3_$name"; else cp "$2" "$dir/seed_$name"; fi
}
for f in "$src"/data/tires/*.tir "$src"/tests/tire/data/*.tir; do [ -f "$f" ] && seed tir_fuzz "$f"; done
for f in "$src"/data/vehicles/*.json "$src"/experiments/scenarios/*.json "$src"/experiments/campaigns/*.json "$src"/data/logs/*.json; do
  seed json_fuzz "$f"
done
for f in "$src"/fuzz/seeds/log/*; do
  case "$f" in
    *.vbo) seed log_fuzz "$f" 003 ;;
    *spec*.csv) seed log_fuzz "$f" 001; seed log_fuzz "$f" 000 ;;
    *.csv) seed log_fuzz "$f" 002 ;;
  esac
done
for f in "$src"/data/logs/*.json; do seed log_fuzz "$f" 004; done

# Dictionaries: the JSON keys and the .tir keys the seeds use.
grep -ahoE '"[A-Za-z_][A-Za-z0-9_.]*"' "$work"/json_fuzz/seed_* | sort -u >"$work/json.dict"
grep -ahoE '^[A-Za-z_][A-Za-z0-9_]*' "$work"/tir_fuzz/seed_* | sort -u | sed 's/.*/"&"/' >"$work/tir.dict"
printf '"["\n"]"\n"="\n"$"\n"\x27"\n' >>"$work/tir.dict"

status=0
for t in tir_fuzz json_fuzz log_fuzz; do
  dict=()
  case $t in tir_fuzz) dict=(-dict="$work/tir.dict") ;; json_fuzz) dict=(-dict="$work/json.dict") ;; esac
  echo "== $t: ${seconds} s"
  if ! "$build/fuzz/$t" "$work/$t" "${dict[@]}" -max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048 -max_len=65536 \
      -artifact_prefix="$art/$t-" -print_final_stats=1 >"$build/fuzz-$t.log" 2>&1; then
    echo "FINDING in $t (input in $art, log in $build/fuzz-$t.log):"
    grep -E "ERROR|SUMMARY|runtime error|Test unit written" "$build/fuzz-$t.log" | head -20
    status=1
  else
    grep -E "^stat::number_of_executed_units|^stat::peak_rss_mb|cov:" "$build/fuzz-$t.log" | tail -3
  fi
done
exit $status
