#!/usr/bin/env bash
# Starts a one-node Slurm cluster on this machine (Debian's slurm-wlm and
# munge: slurmctld and slurmd on localhost), renders an image as an array
# job of tiles, merges them, compares the result with a whole render bit for
# bit, and stops the cluster. Run as root on a machine without Slurm of its
# own; installs the two packages if missing.
#
#   farm/slurm_local.sh [TILES]        (default 8)
set -euo pipefail
cd "$(dirname "$0")/.."
tiles=${1:-8}
imp=$PWD/target/release/imp
[[ -x $imp ]] || cargo build --release
if ! command -v slurmctld > /dev/null || ! command -v munged > /dev/null; then
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq
  apt-get install -y -qq --no-install-recommends slurm-wlm munge > /dev/null
fi
start=$(date +%s)
cluster=$(mktemp -d /tmp/imp-slurm.XXXXXX)
chmod 755 "$cluster"
host=$(hostname -s)
export SLURM_CONF=$cluster/slurm.conf
cat > "$SLURM_CONF" <<CONF
ClusterName=imp
SlurmctldHost=$host
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
MpiDefault=none
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
ReturnToService=2
SchedulerType=sched/builtin
StateSaveLocation=$cluster/state
SlurmdSpoolDir=$cluster/spool
SlurmctldPidFile=$cluster/slurmctld.pid
SlurmdPidFile=$cluster/slurmd.pid
SlurmctldLogFile=$cluster/slurmctld.log
SlurmdLogFile=$cluster/slurmd.log
NodeName=$host CPUs=$(nproc) State=UNKNOWN
PartitionName=local Nodes=$host Default=YES MaxTime=INFINITE State=UP
CONF
mkdir -p "$cluster/state" "$cluster/spool" "$cluster/munge" "$cluster/out"
# munge: a key of this cluster's own, and a daemon on a socket of its own.
dd if=/dev/urandom of="$cluster/munge/munge.key" bs=1024 count=1 status=none
chmod 400 "$cluster/munge/munge.key"
socket=$cluster/munge/munge.socket
munged --force --key-file="$cluster/munge/munge.key" --socket="$socket" \
  --pid-file="$cluster/munge/munged.pid" --log-file="$cluster/munge/munged.log" --seed-file="$cluster/munge/seed"
cat >> "$SLURM_CONF" <<CONF
AuthInfo=socket=$socket
CONF
stop() {
  for pid in slurmd.pid slurmctld.pid munge/munged.pid; do
    [[ -f $cluster/$pid ]] && kill "$(cat "$cluster/$pid")" 2> /dev/null || true
  done
  sleep 1
  rm -rf "$cluster"
}
trap stop EXIT
slurmctld -f "$SLURM_CONF"
slurmd -f "$SLURM_CONF"
for _ in $(seq 1 60); do
  sinfo -h -o %T 2> /dev/null | grep -qE '^(idle|mixed|allocated)' && break
  sleep 1
done
sinfo
flags=(--size 257x193 --aa 2 --shadows)
IMP=$imp sbatch --wait --array=1-"$tiles" --output="$cluster/out/slurm-%A_%a.out" \
  farm/slurm_array.sbatch tiles "$PWD/examples/csg.imp" "$cluster/out" "$tiles" "${flags[@]}"
"$imp" merge "$cluster/tiled.png" "$cluster"/out/tile_*.png
"$imp" render examples/csg.imp -o "$cluster/whole.png" "${flags[@]}"
cmp "$cluster/whole.png" "$cluster/tiled.png"
echo "slurm: $tiles tiles as an array job merge into the whole render, bit for bit ($(($(date +%s) - start)) s)"
