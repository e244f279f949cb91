#!/usr/bin/env bash
# Manage a real single-node Slurm cluster (Debian's slurm-wlm + munge) for the
# integration tests. Root, no systemd: every daemon is started and stopped here.
#
# Usage:
#   .ci/slurm.sh install        apt-get install slurm-wlm and munge, only if missing
#   .ci/slurm.sh start DIR      write DIR/slurm.conf (+ state/spool/log/pid dirs and the
#                               jobcomp file) and start munged, slurmctld, slurmd; wait
#                               until the node is idle (60 s, else print logs, exit 1)
#   .ci/slurm.sh stop DIR       scancel every job, wait for squeue to be empty (30 s),
#                               stop slurmd and slurmctld (and munged if start started
#                               it) by their pid files. Idempotent, never fails.
#
# DIR must be an absolute directory (e.g. from mktemp -d); nothing in /etc/slurm is
# written: every daemon and client is pointed at DIR/slurm.conf through SLURM_CONF.
#
# How the caller gets SLURM_CONF: `start` prints exactly one line on stdout,
#   export SLURM_CONF=DIR/slurm.conf
# (all progress goes to stderr), so a caller does
#   eval "$(.ci/slurm.sh start "$dir")"
# which is the same as setting SLURM_CONF="$dir/slurm.conf" itself after `start`.
#
# Files under DIR: slurm.conf, state/ (StateSaveLocation), spool/ (SlurmdSpoolDir),
# log/slurmctld.log, log/slurmd.log, run/slurmctld.pid, run/slurmd.pid,
# jobcomp.txt (JobCompType=jobcomp/filetxt: one line per finished job, with JobState),
# munged.pid (only when this script started munged; munged's own pid file is
# /run/munge/munged.pid).
#
# Environment: SLURM_CI_CTLD_PORT (default 6817), SLURM_CI_SLURMD_PORT (default 6818).
set -uo pipefail

log() { echo "slurm.sh: $*" >&2; }
die() { log "error: $*"; exit 1; }

# Is process $1 alive (a zombie waiting to be reaped counts as gone)?
alive() {
  kill -0 "$1" 2>/dev/null || return 1
  local st
  st=$(sed -n 's/^[0-9]* (.*) \([A-Z]\).*/\1/p' "/proc/$1/stat" 2>/dev/null)
  [ "$st" != Z ]
}

# Is the process whose pid is in file $1 alive?
pid_alive() {
  local f=$1 pid
  [ -s "$f" ] || return 1
  pid=$(cat "$f" 2>/dev/null) || return 1
  [[ $pid =~ ^[0-9]+$ ]] || return 1
  alive "$pid"
}

# Stop the process whose pid is in file $1 (named $2): TERM, wait up to 20 s, then KILL.
stop_pidfile() {
  local f=$1 name=$2 pid i
  if ! pid_alive "$f"; then
    rm -f "$f"
    return 0
  fi
  pid=$(cat "$f")
  log "stopping $name (pid $pid)"
  kill -TERM "$pid" 2>/dev/null || true
  for ((i = 0; i < 200; i++)); do
    alive "$pid" || break
    sleep 0.1
  done
  if alive "$pid"; then
    log "$name (pid $pid) still running after 20 s: SIGKILL"
    kill -KILL "$pid" 2>/dev/null || true
    for ((i = 0; i < 50; i++)); do
      alive "$pid" || break
      sleep 0.1
    done
  fi
  rm -f "$f"
}

check_dir() {
  [ $# -eq 1 ] && [ -n "$1" ] || die "usage: $0 start|stop DIR"
  case $1 in
    /*) ;;
    *) die "DIR must be an absolute path, got '$1'" ;;
  esac
}

cmd_install() {
  if command -v sbatch >/dev/null && command -v slurmctld >/dev/null \
    && command -v slurmd >/dev/null && command -v munged >/dev/null; then
    log "slurm-wlm and munge already installed"
    return 0
  fi
  export DEBIAN_FRONTEND=noninteractive
  local apt=(apt-get install -y -q -o Dpkg::Options::=--force-confdef
    -o Dpkg::Options::=--force-confold slurm-wlm munge)
  log "installing slurm-wlm and munge"
  if ! "${apt[@]}" >/tmp/slurm-sh-apt.log 2>&1; then
    log "apt-get install failed; running apt-get update and retrying"
    apt-get update -q >>/tmp/slurm-sh-apt.log 2>&1 || true
    if ! "${apt[@]}" >>/tmp/slurm-sh-apt.log 2>&1; then
      cat /tmp/slurm-sh-apt.log >&2
      die "apt-get install slurm-wlm munge failed"
    fi
  fi
  rm -f /tmp/slurm-sh-apt.log
  command -v sbatch >/dev/null && command -v slurmctld >/dev/null \
    || die "sbatch/slurmctld still missing after install"
  log "installed: slurm-wlm $(dpkg-query -W -f '${Version}' slurm-wlm 2>/dev/null)"
}

munge_ok() { munge -n 2>/dev/null | unmunge >/dev/null 2>&1; }

start_munge() {
  local dir=$1 i
  if munge_ok; then
    log "munged already running"
    return 0
  fi
  [ -s /etc/munge/munge.key ] || die "/etc/munge/munge.key missing (is munge installed?)"
  id munge >/dev/null 2>&1 || die "no munge user (is munge installed?)"
  mkdir -p /run/munge
  chown munge:munge /run/munge
  chmod 0755 /run/munge
  # A stale pid file or socket from a killed munged makes a new one refuse to start.
  if [ -e /run/munge/munged.pid ] && ! pid_alive /run/munge/munged.pid; then
    rm -f /run/munge/munged.pid
  fi
  rm -f /run/munge/munge.socket.2 /run/munge/munge.socket.2.lock 2>/dev/null || true
  log "starting munged"
  runuser -u munge -- /usr/sbin/munged || die "munged failed to start"
  for ((i = 0; i < 100; i++)); do
    munge_ok && break
    sleep 0.1
  done
  munge_ok || die "munged does not answer (munge -n | unmunge)"
  # Remember that this script started it, so that stop ends it.
  cp /run/munge/munged.pid "$dir/munged.pid"
}

print_logs() {
  local dir=$1 f
  for f in "$dir"/log/slurmctld.log "$dir"/log/slurmd.log; do
    [ -f "$f" ] || continue
    echo "===== $f =====" >&2
    tail -n 100 "$f" >&2
  done
}

cmd_start() {
  check_dir "$@"
  local dir=$1
  command -v slurmctld >/dev/null || die "slurm not installed: run '$0 install' first"
  mkdir -p "$dir" "$dir/state" "$dir/spool" "$dir/log" "$dir/run"
  # The daemons run as root (SlurmUser=root), so DIR's mode (mktemp's 0700) is fine.
  touch "$dir/jobcomp.txt"
  local conf=$dir/slurm.conf
  export SLURM_CONF=$conf

  if pid_alive "$dir/run/slurmctld.pid" || pid_alive "$dir/run/slurmd.pid"; then
    die "a cluster from $dir is already running (run '$0 stop $dir' first)"
  fi

  local host cpus mem
  host=$(hostname -s)
  cpus=$(nproc)
  mem=$(slurmd -C 2>/dev/null | sed -n 's/.*RealMemory=\([0-9]*\).*/\1/p' | head -n1)
  [ -n "$mem" ] || mem=1000
  cat >"$conf" <<EOF
# Written by .ci/slurm.sh start: a one-node cluster for the integration tests.
ClusterName=gamenav-ci
SlurmctldHost=$host(127.0.0.1)
SlurmctldPort=${SLURM_CI_CTLD_PORT:-6817}
SlurmdPort=${SLURM_CI_SLURMD_PORT:-6818}
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
MpiDefault=none
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/filetxt
JobCompLoc=$dir/jobcomp.txt
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
SchedulerType=sched/backfill
MailProg=/bin/true
DependencyParameters=kill_invalid_depend
MinJobAge=300
ReturnToService=2
KillWait=30
InactiveLimit=0
StateSaveLocation=$dir/state
SlurmdSpoolDir=$dir/spool
SlurmctldPidFile=$dir/run/slurmctld.pid
SlurmdPidFile=$dir/run/slurmd.pid
SlurmctldLogFile=$dir/log/slurmctld.log
SlurmdLogFile=$dir/log/slurmd.log
SlurmctldDebug=info
SlurmdDebug=info
NodeName=$host NodeAddr=127.0.0.1 CPUs=$cpus RealMemory=$mem State=UNKNOWN
PartitionName=ci Nodes=$host Default=YES MaxTime=INFINITE State=UP
EOF

  local t0=$SECONDS
  start_munge "$dir"
  log "starting slurmctld"
  slurmctld -f "$conf" || { print_logs "$dir"; die "slurmctld failed to start"; }
  log "starting slurmd"
  slurmd -f "$conf" || { print_logs "$dir"; die "slurmd failed to start"; }

  local state="" i
  for ((i = 0; i < 600; i++)); do
    state=$(sinfo -h -o %T 2>/dev/null | head -n1)
    [ "$state" = idle ] && break
    sleep 0.1
  done
  if [ "$state" != idle ]; then
    log "node not idle after 60 s (sinfo says '${state:-nothing}')"
    sinfo >&2 || true
    print_logs "$dir"
    exit 1
  fi
  log "cluster up in $((SECONDS - t0)) s: node $host idle ($cpus CPUs, RealMemory=$mem)"
  echo "export SLURM_CONF=$conf"
}

cmd_stop() {
  check_dir "$@"
  local dir=$1 i ids
  export SLURM_CONF=$dir/slurm.conf
  if [ -f "$SLURM_CONF" ] && pid_alive "$dir/run/slurmctld.pid"; then
    ids=$(squeue -h -o %A 2>/dev/null | tr '\n' ' ')
    if [ -n "${ids// /}" ]; then
      log "cancelling jobs: $ids"
      # shellcheck disable=SC2086
      scancel $ids 2>/dev/null || true
      for ((i = 0; i < 300; i++)); do
        ids=$(squeue -h -o %A 2>/dev/null) || break
        [ -z "$ids" ] && break
        sleep 0.1
      done
      [ -n "$ids" ] && log "warning: jobs still in squeue after 30 s: $(echo $ids)"
    fi
  fi
  stop_pidfile "$dir/run/slurmd.pid" slurmd
  stop_pidfile "$dir/run/slurmctld.pid" slurmctld
  if [ -f "$dir/munged.pid" ]; then
    if pid_alive "$dir/munged.pid" && [ "$(cat "$dir/munged.pid")" = "$(cat /run/munge/munged.pid 2>/dev/null)" ]; then
      stop_pidfile "$dir/munged.pid" munged
    else
      rm -f "$dir/munged.pid"
    fi
  fi
  return 0
}

case ${1:-} in
  install) shift; cmd_install "$@" ;;
  start) shift; cmd_start "$@" ;;
  stop) shift; cmd_stop "$@" || true; exit 0 ;;
  *)
    echo "usage: $0 install | start DIR | stop DIR" >&2
    exit 2
    ;;
esac
