#!/usr/bin/env bash
# End-to-end check of the Slurm path on this machine: installs Slurm and MUNGE from
# Debian's packages (needs root and apt), starts a one-node cluster on the loopback
# address (private MUNGE daemon, controller and node daemon, all in a temporary
# folder, no cgroups), submits a render as a job array of parts plus the dependent
# merge job with submit.sh, waits for them, and compares the merged image with a
# single-machine render byte for byte.
#
#   scripts/slurm/test-local.sh [PARTS]
#
# Manual or optional CI step; not part of `cargo test`. Exits 0 when the images match.
set -euo pipefail

parts=${1:-4}
repo=$(cd "$(dirname "$0")/../.." && pwd)
scene=$repo/tests/data/cornell.ray
render_args=(--resolution 64x48 --samples 2)

say() { echo "== $*"; }

if ! command -v slurmctld >/dev/null || ! command -v slurmd >/dev/null || ! command -v munged >/dev/null; then
    say "installing slurm-wlm and munge from Debian's packages"
    apt-get update
    DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends slurm-wlm munge
fi
say "$(slurmctld -V), $(munged --version 2>&1 | head -n 1)"

say "building rayfile"
(cd "$repo" && cargo build --release --quiet)
export RAYFILE=$repo/target/release/rayfile

tmp=$(mktemp -d /tmp/rayfile-slurm.XXXXXX)
chmod 755 "$tmp"
pids=()
cleanup() {
    local status=$?
    # Stop only the daemons this script started, newest first.
    for ((i = ${#pids[@]} - 1; i >= 0; i--)); do
        kill "${pids[i]}" 2>/dev/null || true
    done
    for pid in "${pids[@]}"; do
        wait "$pid" 2>/dev/null || true
    done
    if [ "$status" -ne 0 ]; then
        echo "== FAILED; logs:" >&2
        for f in "$tmp"/*.log "$tmp"/work/*.log; do
            [ -f "$f" ] && { echo "--- $f" >&2; tail -n 30 "$f" >&2; }
        done
    fi
    rm -rf "$tmp"
    exit "$status"
}
trap cleanup EXIT

say "starting munged (private key and socket)"
mkdir -p "$tmp/munge"
chmod 700 "$tmp/munge"
mungekey --create --keyfile="$tmp/munge/munge.key"
chmod 755 "$tmp/munge"
munged --foreground --force --key-file="$tmp/munge/munge.key" --socket="$tmp/munge/socket" \
    --pid-file="$tmp/munge/munged.pid" --seed-file="$tmp/munge/seed" --log-file="$tmp/munged.log" \
    >"$tmp/munged.log" 2>&1 &
pids+=($!)
for _ in $(seq 100); do [ -S "$tmp/munge/socket" ] && break; sleep 0.1; done
munge -S "$tmp/munge/socket" -n | unmunge -S "$tmp/munge/socket" >/dev/null

port=$((20000 + RANDOM % 20000))
cpus=$(nproc)
mkdir -p "$tmp/state" "$tmp/spool" "$tmp/work"
export SLURM_CONF=$tmp/slurm.conf
cat >"$SLURM_CONF" <<CONF
ClusterName=rayfiletest
SlurmctldHost=localhost(127.0.0.1)
SlurmctldPort=$port
SlurmdPort=$((port + 1))
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
AuthInfo=socket=$tmp/munge/socket
CredType=cred/munge
StateSaveLocation=$tmp/state
SlurmdSpoolDir=$tmp/spool
SlurmctldPidFile=$tmp/slurmctld.pid
SlurmdPidFile=$tmp/slurmd.pid
SlurmctldLogFile=$tmp/slurmctld.log
SlurmdLogFile=$tmp/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
MpiDefault=none
MailProg=/bin/true
MinJobAge=600
NodeName=localhost NodeAddr=127.0.0.1 CPUs=$cpus State=UNKNOWN
PartitionName=local Nodes=localhost Default=YES MaxTime=INFINITE State=UP
CONF

say "starting slurmctld and slurmd on 127.0.0.1 (ports $port, $((port + 1)))"
slurmctld -D -i >"$tmp/slurmctld.out" 2>&1 &
pids+=($!)
slurmd -D -N localhost >"$tmp/slurmd.out" 2>&1 &
pids+=($!)
for _ in $(seq 300); do
    state=$(sinfo -h -n localhost -o %t 2>/dev/null || true)
    [ "$state" = idle ] && break
    sleep 0.2
done
sinfo
[ "$state" = idle ] || { echo "the node did not become idle (state: '$state')" >&2; exit 1; }

say "single-machine render"
"$RAYFILE" render "$scene" "${render_args[@]}" -o "$tmp/single.pfm"

say "submitting $parts parts and the merge job"
cd "$tmp/work"
ids=$(RAYFILE_WORK_DIR="$tmp/work/parts" "$repo/scripts/slurm/submit.sh" "$scene" "$parts" "$tmp/merged.pfm" \
    "${render_args[@]}")
echo "$ids"
array=$(sed -n 's/^array=\([0-9]*\) merge=\([0-9]*\)$/\1/p' <<<"$ids")
merge=$(sed -n 's/^array=\([0-9]*\) merge=\([0-9]*\)$/\2/p' <<<"$ids")

job_state() { scontrol show job "$1" 2>/dev/null | sed -n 's/.*JobState=\([A-Z_]*\).*/\1/p' | sort -u | tr '\n' ' '; }
for _ in $(seq 1200); do
    s=$(job_state "$merge")
    case $s in
        "COMPLETED ") break ;;
        *FAILED* | *CANCELLED* | *TIMEOUT* | *NODE_FAIL*) break ;;
    esac
    sleep 0.5
done
say "array job $array: $(job_state "$array")"
say "merge job $merge: $(job_state "$merge")"
squeue --states=all -o "%.12i %.16j %.10T %.10M" || true
for f in "$tmp"/work/*.log; do echo "--- $(basename "$f")"; cat "$f"; done
[ "$(job_state "$merge")" = "COMPLETED " ] || { echo "the merge job did not complete" >&2; exit 1; }

say "comparing"
ls -l "$tmp/work/parts" "$tmp/single.pfm" "$tmp/merged.pfm"
if cmp "$tmp/single.pfm" "$tmp/merged.pfm"; then
    say "PASS: the merged image of $parts Slurm array tasks equals the single-machine render byte for byte"
else
    say "FAIL: the merged image differs from the single-machine render"
    exit 1
fi
