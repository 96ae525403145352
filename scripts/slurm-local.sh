#!/usr/bin/env bash
# A one-node Slurm cluster on this machine, for the tests of
# `granwgpu reproduce --submit slurm` (tests/slurm.rs) and for trying the
# cluster workflow without a cluster.
#
#   scripts/slurm-local.sh start   # munged, slurmctld and slurmd; waits until the node is idle
#   scripts/slurm-local.sh stop    # stops them
#   scripts/slurm-local.sh status  # sinfo
#
# Needs root and Debian's packages slurmctld, slurmd, slurm-client and munge
# (.ci/run installs them). Everything the daemons write goes under
# $GRANWGPU_SLURM_DIR (default /tmp/granwgpu-slurm); the configuration is
# written there too and found through SLURM_CONF, which the clients read:
# export SLURM_CONF=$GRANWGPU_SLURM_DIR/slurm.conf (the default Debian path
# /etc/slurm/slurm.conf is also written when it does not exist, so that
# sbatch works without it).
set -euo pipefail
dir="${GRANWGPU_SLURM_DIR:-/tmp/granwgpu-slurm}"
conf="$dir/slurm.conf"

need() {
  for c in munged slurmctld slurmd sbatch sinfo; do
    command -v "$c" >/dev/null 2>&1 || {
      echo "slurm-local: $c not found: apt-get install slurmctld slurmd slurm-client munge" >&2
      exit 2
    }
  done
  [ "$(id -u)" = 0 ] || { echo "slurm-local: must run as root (the daemons run as SlurmUser=root)" >&2; exit 2; }
}

write_conf() {
  local host cpus mem
  host="$(hostname -s)"
  cpus="$(nproc)"
  mem="$(awk '/MemTotal/ {print int($2 / 1024 * 0.9)}' /proc/meminfo)"
  mkdir -p "$dir"/{spool,state,log,run}
  cat >"$conf" <<EOF
# Written by granwgpu scripts/slurm-local.sh: a one-node test cluster.
ClusterName=granwgpu-local
SlurmctldHost=$host
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
SchedulerType=sched/backfill
AccountingStorageType=accounting_storage/none
JobAcctGatherType=jobacct_gather/none
JobCompType=jobcomp/none
MpiDefault=none
ReturnToService=2
SlurmctldPidFile=$dir/run/slurmctld.pid
SlurmdPidFile=$dir/run/slurmd.pid
SlurmdSpoolDir=$dir/spool
StateSaveLocation=$dir/state
SlurmctldLogFile=$dir/log/slurmctld.log
SlurmdLogFile=$dir/log/slurmd.log
SlurmctldPort=6817
SlurmdPort=6818
KillWait=10
MinJobAge=300
NodeName=$host CPUs=$cpus RealMemory=$mem State=UNKNOWN
PartitionName=debug Nodes=$host Default=YES MaxTime=INFINITE State=UP
EOF
  if [ ! -e /etc/slurm/slurm.conf ]; then
    mkdir -p /etc/slurm
    cp "$conf" /etc/slurm/slurm.conf
  fi
}

start() {
  need
  write_conf
  export SLURM_CONF="$conf"
  if [ ! -s /etc/munge/munge.key ]; then
    mkdir -p /etc/munge
    dd if=/dev/urandom of=/etc/munge/munge.key bs=1024 count=1 status=none
    chmod 400 /etc/munge/munge.key
  fi
  mkdir -p /run/munge /var/lib/munge /var/log/munge
  if ! pgrep -x munged >/dev/null; then
    munged --force
  fi
  pgrep -x slurmctld >/dev/null || slurmctld -f "$conf"
  pgrep -x slurmd >/dev/null || slurmd -f "$conf"
  for _ in $(seq 1 60); do
    if sinfo -h -o '%T' 2>/dev/null | grep -qE '^(idle|mixed|allocated)'; then
      echo "slurm-local: one-node cluster up ($(hostname -s), $(nproc) CPUs); export SLURM_CONF=$conf"
      return 0
    fi
    # A node left DOWN by an earlier run comes back at once.
    scontrol update nodename="$(hostname -s)" state=resume >/dev/null 2>&1 || true
    sleep 1
  done
  echo "slurm-local: the node did not come up; see $dir/log/" >&2
  sinfo >&2 || true
  exit 1
}

stop() {
  for d in slurmd slurmctld; do
    pkill -x "$d" 2>/dev/null || true
  done
  echo "slurm-local: stopped"
}

case "${1:-}" in
  start) start ;;
  stop) stop ;;
  status) SLURM_CONF="$conf" sinfo ;;
  *) echo "usage: $0 start|stop|status" >&2; exit 2 ;;
esac
