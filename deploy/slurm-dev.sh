#!/usr/bin/env bash
# A single-host development Slurm from Debian 12's packages (Slurm 22.05), for demd's Slurm
# executor: its development, its tests and a quick try. Not for production.
#
#   deploy/slurm-dev.sh start          install slurm-wlm and munge if missing, write a slurm.conf
#                                      for this machine, start munged, slurmctld and slurmd, wait
#                                      until the node is idle, print the `export SLURM_CONF=` line
#   deploy/slurm-dev.sh stop [--purge] cancel the dev cluster's jobs, stop the daemons this script
#                                      started; --purge also removes the dev folder
#   deploy/slurm-dev.sh status         what runs, sinfo, squeue
#
# Everything (config, state, spool, logs, pid files, the job completion log) lives in one dev
# folder, $DEMD_SLURM_DEV_DIR (default /var/tmp/demd-slurm-dev). The tools find the config
# through SLURM_CONF; as a convenience /etc/slurm/slurm.conf becomes a symlink to it when that
# path is free (a real config there is never touched). Runs as root. No cgroups (proctrack/
# linuxproc, task/none, jobacct_gather/none), so it works in containers and VMs.
#
# Accounting: Slurm 22.05 has no accounting_storage/filetxt any more (only none and slurmdbd), so
# `sacct -j ID` needs slurmdbd. DEMD_SLURM_DEV_ACCOUNTING picks:
#   dbd      (default) slurmdbd with a private MariaDB in the dev folder: `sacct -j ID` works as
#            on a real cluster (installs slurmdbd, slurm-wlm-mysql-plugin, mariadb-server)
#   jobcomp  no slurmdbd; jobcomp/filetxt writes <dir>/jobcomp.txt and only `sacct -c -j ID`
#            answers (one record per job end, no steps); plain `sacct` says accounting is off
# DEMD_SLURM_DEV_CRED_EXPIRE (default 10, Slurm's default 120): seconds a requeued job waits.
set -euo pipefail

DEV_DIR=${DEMD_SLURM_DEV_DIR:-/var/tmp/demd-slurm-dev}
ACCOUNTING=${DEMD_SLURM_DEV_ACCOUNTING:-dbd}
# job credential lifetime; a requeued job waits this long (+1 s) before it may start again.
# Slurm's default (and a real cluster's, likely) is 120 s; 10 s keeps requeue tests short
CRED_EXPIRE=${DEMD_SLURM_DEV_CRED_EXPIRE:-10}
CONF=$DEV_DIR/etc/slurm.conf
ETC_CONF=/etc/slurm/slurm.conf
MARKER=$DEV_DIR/.demd-slurm-dev
MUNGE_SOCKET_DIR=/run/munge
NODE=$(hostname -s)
CLUSTER=demd-dev
MYSQL_SOCKET=$DEV_DIR/mysql/mysqld.sock

die() { echo "slurm-dev: error: $*" >&2; exit 1; }
say() { echo "slurm-dev: $*"; }

# die with the tail of a daemon's log
die_log() {
  local what=$1 log=$2
  echo "slurm-dev: error: $what" >&2
  if [ -r "$log" ]; then
    echo "---- last lines of $log ----" >&2
    tail -n 25 "$log" >&2
  fi
  exit 1
}

[ "$(id -u)" -eq 0 ] || die "run as root (it installs packages and starts daemons)"
case "$DEV_DIR" in
  /?*) ;;
  *) die "DEMD_SLURM_DEV_DIR must be an absolute path, not '$DEV_DIR'" ;;
esac
case "$CRED_EXPIRE" in
  '' | *[!0-9]*) die "DEMD_SLURM_DEV_CRED_EXPIRE must be whole seconds, not '$CRED_EXPIRE'" ;;
esac
case "$ACCOUNTING" in
  dbd | jobcomp) ;;
  *) die "DEMD_SLURM_DEV_ACCOUNTING must be dbd or jobcomp, not '$ACCOUNTING'" ;;
esac

# whether a pid runs as the program named (a zombie does not count)
pid_runs() {
  local pid=$1 comm=$2
  [ -r "/proc/$pid/stat" ] && [ "$(cat "/proc/$pid/comm" 2>/dev/null)" = "$comm" ] || return 1
  [ "$(sed -n 's/^.*) \(.\).*$/\1/p' "/proc/$pid/stat" 2>/dev/null)" != Z ]
}

# the pid in a pid file if that process runs and is the program named; empty otherwise
live_pid() {
  local file=$1 comm=$2 pid
  [ -r "$file" ] || return 0
  pid=$(tr -dc 0-9 <"$file")
  [ -n "$pid" ] && pid_runs "$pid" "$comm" && echo "$pid"
  return 0
}

# pid files of the daemons, as the generated configs name them
MUNGED_PID=$DEV_DIR/munge/munged.pid
MYSQLD_PID=$DEV_DIR/mysql/mysqld.pid
SLURMDBD_PID=$DEV_DIR/run/slurmdbd.pid
SLURMCTLD_PID=$DEV_DIR/run/slurmctld.pid
SLURMD_PID=$DEV_DIR/run/slurmd.pid

install_packages() {
  local packages=(slurm-wlm slurmctld slurmd slurm-client munge)
  [ "$ACCOUNTING" = dbd ] && packages+=(slurmdbd slurm-wlm-mysql-plugin mariadb-server)
  local missing=() p
  for p in "${packages[@]}"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" \
      || missing+=("$p")
  done
  ((${#missing[@]})) || return 0
  say "installing ${missing[*]}"
  local log=$DEV_DIR/log/apt.log
  # the packages' postinst scripts try to start services; without systemd that fails harmlessly
  { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq \
    --no-install-recommends "${missing[@]}"; } >"$log" 2>&1 \
    || die_log "apt-get install ${missing[*]} failed" "$log"
}

munge_works() { munge -n 2>/dev/null | unmunge >/dev/null 2>&1; }

start_munge() {
  # a key: Debian's munge package makes one on install; make one if it is gone
  if [ ! -s /etc/munge/munge.key ]; then
    say "creating /etc/munge/munge.key"
    install -d -o munge -g munge -m 0700 /etc/munge
    mungekey --create --keyfile=/etc/munge/munge.key
    chown munge:munge /etc/munge/munge.key
    chmod 0600 /etc/munge/munge.key
  fi
  if [ -n "$(live_pid "$MUNGED_PID" munged)" ]; then
    say "munged already running (pid $(live_pid "$MUNGED_PID" munged))"
    return
  fi
  if munge_works; then
    # a munged we did not start (say the system's service) answers on the default socket: use it
    say "using the munged that already answers on $MUNGE_SOCKET_DIR (not started by this script)"
    return
  fi
  # munged is strict about ownership and modes of its folders; it runs as user munge
  install -d -o munge -g munge -m 0755 "$MUNGE_SOCKET_DIR"
  install -d -o munge -g munge -m 0700 "$DEV_DIR/munge"
  runuser -u munge -- munged --pid-file="$MUNGED_PID" --log-file="$DEV_DIR/munge/munged.log" \
    --seed-file="$DEV_DIR/munge/munged.seed" \
    || die_log "munged did not start" "$DEV_DIR/munge/munged.log"
  local i
  for i in $(seq 50); do
    munge_works && { say "munged started (pid $(live_pid "$MUNGED_PID" munged))"; return; }
    sleep 0.2
  done
  die_log "munged started but 'munge -n | unmunge' fails" "$DEV_DIR/munge/munged.log"
}

# RealMemory in MB: MemTotal less 5 % (at least 256 MB) so that slurmd never reports less than the
# config says (a node with less memory than configured is drained)
real_memory_mb() {
  local total margin
  total=$(awk '/^MemTotal:/ {print int($2 / 1024)}' /proc/meminfo)
  margin=$((total / 20))
  ((margin < 256)) && margin=256
  echo $((total - margin))
}

write_slurm_conf() {
  local cpus mem storage
  cpus=$(nproc)
  mem=$(real_memory_mb)
  if [ "$ACCOUNTING" = dbd ]; then
    storage="AccountingStorageType=accounting_storage/slurmdbd
AccountingStorageHost=localhost
AccountingStoreFlags=job_comment"
  else
    storage="AccountingStorageType=accounting_storage/none"
  fi
  cat >"$CONF.new" <<EOF
# Written by deploy/slurm-dev.sh on every start: a single-host development Slurm. Do not edit;
# change the script.
ClusterName=$CLUSTER
SlurmctldHost=$NODE(127.0.0.1)
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
# credential lifetime = how long a requeued job waits before it may start again (default 120)
AuthInfo=cred_expire=$CRED_EXPIRE
SlurmctldPort=6817
SlurmdPort=6818
StateSaveLocation=$DEV_DIR/state
SlurmdSpoolDir=$DEV_DIR/spool
SlurmctldPidFile=$SLURMCTLD_PID
SlurmdPidFile=$SLURMD_PID
SlurmctldLogFile=$DEV_DIR/log/slurmctld.log
SlurmdLogFile=$DEV_DIR/log/slurmd.log
SlurmctldDebug=info
SlurmdDebug=info
MailProg=/bin/true

# no cgroups: works in containers and VMs
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
MpiDefault=none

SchedulerType=sched/backfill
# schedule every 5 s, not 60 (main) and 30 (backfill): pending jobs start sooner
SchedulerParameters=sched_interval=5,bf_interval=5
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
# a node whose slurmd comes back is usable again at once, whatever took it down
ReturnToService=2
SlurmdTimeout=30
SlurmctldTimeout=30
# the slurmd's hardware report never drains the node for differing from this file
SlurmdParameters=config_overrides
# finished jobs stay in squeue -t all / scontrol show job for MinJobAge seconds
MinJobAge=30
# SIGTERM to SIGKILL on cancel and at the time limit
KillWait=5
InactiveLimit=0
Waittime=0
# batch jobs are requeued after a node failure unless submitted with --no-requeue
JobRequeue=1

$storage
JobCompType=jobcomp/filetxt
JobCompLoc=$DEV_DIR/jobcomp.txt

NodeName=$NODE NodeAddr=127.0.0.1 CPUs=$cpus RealMemory=$mem State=UNKNOWN
PartitionName=debug Nodes=$NODE Default=YES MaxTime=INFINITE State=UP
EOF
  if [ -f "$CONF" ] && cmp -s "$CONF" "$CONF.new"; then
    rm "$CONF.new"
  else
    if [ -n "$(live_pid "$SLURMCTLD_PID" slurmctld)$(live_pid "$SLURMD_PID" slurmd)" ]; then
      say "note: slurm.conf changed but the daemons run with the old one: run stop, then start"
    fi
    mv "$CONF.new" "$CONF"
  fi
}

# whether a TCP port is listened on (from /proc, so that no ss or netstat is needed)
port_in_use() {
  local hex
  hex=$(printf '%04X' "$1")
  awk -v p=":$hex" 'NR > 1 && $4 == "0A" && substr($2, length($2) - 4) == p {f = 1} END {exit !f}' \
    /proc/net/tcp /proc/net/tcp6 2>/dev/null
}

# /etc/slurm/slurm.conf -> the dev config, when that path is free or already ours
link_etc_conf() {
  if [ -L "$ETC_CONF" ] && [ "$(readlink "$ETC_CONF")" = "$CONF" ]; then
    return
  fi
  if [ -e "$ETC_CONF" ] || [ -L "$ETC_CONF" ]; then
    say "note: $ETC_CONF exists and is left alone; the tools need SLURM_CONF=$CONF"
    return
  fi
  install -d -m 0755 /etc/slurm
  ln -s "$CONF" "$ETC_CONF"
  say "linked $ETC_CONF -> $CONF"
}

# --- slurmdbd and its MariaDB (accounting=dbd) ---

start_mysql() {
  if [ -n "$(live_pid "$MYSQLD_PID" mariadbd)" ]; then
    say "mariadbd already running (pid $(live_pid "$MYSQLD_PID" mariadbd))"
    return
  fi
  install -d -o mysql -g mysql -m 0750 "$DEV_DIR/mysql"
  if [ ! -d "$DEV_DIR/mysql/data/mysql" ]; then
    say "initialising a MariaDB data folder in $DEV_DIR/mysql/data"
    mariadb-install-db --user=mysql --datadir="$DEV_DIR/mysql/data" \
      --auth-root-authentication-method=socket --skip-test-db >"$DEV_DIR/mysql/install.log" 2>&1 \
      || die_log "mariadb-install-db failed" "$DEV_DIR/mysql/install.log"
  fi
  # a private server: no TCP, its own socket; InnoDB sizes that slurmdbd does not warn about
  # (half its recommendations; the buffer pool fills lazily)
  (cd / && exec setsid mariadbd --no-defaults --user=mysql --datadir="$DEV_DIR/mysql/data" \
    --socket="$MYSQL_SOCKET" --pid-file="$MYSQLD_PID" --log-error="$DEV_DIR/mysql/mysqld.log" \
    --skip-networking --innodb-buffer-pool-size=512M --innodb-log-file-size=64M \
    --innodb-lock-wait-timeout=900 </dev/null >/dev/null 2>&1 &)
  local i
  for i in $(seq 60); do
    mariadb-admin --no-defaults --socket="$MYSQL_SOCKET" ping >/dev/null 2>&1 && break
    sleep 0.5
  done
  mariadb-admin --no-defaults --socket="$MYSQL_SOCKET" ping >/dev/null 2>&1 \
    || die_log "mariadbd did not start" "$DEV_DIR/mysql/mysqld.log"
  say "mariadbd started (pid $(live_pid "$MYSQLD_PID" mariadbd))"
  # slurmdbd connects as root over the socket (unix_socket auth: slurmdbd runs as root)
}

write_slurmdbd_conf() {
  cat >"$DEV_DIR/etc/slurmdbd.conf" <<EOF
# Written by deploy/slurm-dev.sh on every start.
AuthType=auth/munge
DbdHost=localhost
DbdPort=6819
SlurmUser=root
PidFile=$SLURMDBD_PID
LogFile=$DEV_DIR/log/slurmdbd.log
DebugLevel=info
StorageType=accounting_storage/mysql
StorageHost=localhost
StorageUser=root
StorageLoc=slurm_acct_db
EOF
  # slurmdbd refuses a config that others can read
  chmod 0600 "$DEV_DIR/etc/slurmdbd.conf"
}

start_slurmdbd() {
  if [ -n "$(live_pid "$SLURMDBD_PID" slurmdbd)" ]; then
    say "slurmdbd already running (pid $(live_pid "$SLURMDBD_PID" slurmdbd))"
    return
  fi
  port_in_use 6819 && die "port 6819 is taken (another slurmdbd? see: ss -ltnp | grep 6819)"
  write_slurmdbd_conf
  # slurmdbd reads its config from the folder of SLURM_CONF
  # (and libmariadb's "localhost" is the unix socket that MYSQL_UNIX_PORT names)
  SLURM_CONF=$CONF MYSQL_UNIX_PORT=$MYSQL_SOCKET slurmdbd \
    || die_log "slurmdbd did not start" "$DEV_DIR/log/slurmdbd.log"
  local i
  for i in $(seq 60); do
    SLURM_CONF=$CONF sacctmgr -n -P list cluster format=cluster >/dev/null 2>&1 && break
    sleep 0.5
  done
  SLURM_CONF=$CONF sacctmgr -n -P list cluster format=cluster >/dev/null 2>&1 \
    || die_log "slurmdbd does not answer sacctmgr" "$DEV_DIR/log/slurmdbd.log"
  say "slurmdbd started (pid $(live_pid "$SLURMDBD_PID" slurmdbd))"
  # the cluster must be known to slurmdbd before slurmctld registers
  if ! SLURM_CONF=$CONF sacctmgr -n -P list cluster format=cluster | grep -qx "$CLUSTER"; then
    SLURM_CONF=$CONF sacctmgr -i add cluster "$CLUSTER" >/dev/null \
      || die "sacctmgr add cluster $CLUSTER failed"
    say "added cluster $CLUSTER to the accounting database"
  fi
}

# --- slurmctld and slurmd ---

start_slurmctld() {
  if [ -n "$(live_pid "$SLURMCTLD_PID" slurmctld)" ]; then
    say "slurmctld already running (pid $(live_pid "$SLURMCTLD_PID" slurmctld))"
    return
  fi
  port_in_use 6817 && die "port 6817 is taken (another slurmctld? see: ss -ltnp | grep 6817)"
  slurmctld -f "$CONF" \
    || die_log "slurmctld did not start" "$DEV_DIR/log/slurmctld.log"
  local i
  for i in $(seq 60); do
    SLURM_CONF=$CONF scontrol ping 2>/dev/null | grep -q 'is UP' && break
    [ -n "$(live_pid "$SLURMCTLD_PID" slurmctld)" ] || [ "$i" -lt 10 ] \
      || die_log "slurmctld exited" "$DEV_DIR/log/slurmctld.log"
    sleep 0.5
  done
  SLURM_CONF=$CONF scontrol ping 2>/dev/null | grep -q 'is UP' \
    || die_log "slurmctld does not answer scontrol ping" "$DEV_DIR/log/slurmctld.log"
  say "slurmctld started (pid $(live_pid "$SLURMCTLD_PID" slurmctld))"
}

start_slurmd() {
  if [ -n "$(live_pid "$SLURMD_PID" slurmd)" ]; then
    say "slurmd already running (pid $(live_pid "$SLURMD_PID" slurmd))"
    return
  fi
  port_in_use 6818 && die "port 6818 is taken (another slurmd? see: ss -ltnp | grep 6818)"
  slurmd -f "$CONF" \
    || die_log "slurmd did not start" "$DEV_DIR/log/slurmd.log"
  local i
  for i in $(seq 20); do
    [ -n "$(live_pid "$SLURMD_PID" slurmd)" ] && break
    sleep 0.5
  done
  [ -n "$(live_pid "$SLURMD_PID" slurmd)" ] || die_log "slurmd exited" "$DEV_DIR/log/slurmd.log"
  say "slurmd started (pid $(live_pid "$SLURMD_PID" slurmd))"
}

node_state() { SLURM_CONF=$CONF sinfo -h -n "$NODE" -o %T 2>/dev/null | head -n 1; }

# wait until the node is idle (or busy with jobs), resuming it once if it is down or drained
wait_node_ready() {
  local i state resumed=0
  for i in $(seq 90); do
    state=$(node_state)
    case "$state" in
      idle | mixed | allocated | completing) say "node $NODE is $state"; return ;;
      down | drained | draining | drain | fail | failing)
        if ((resumed == 0)); then
          say "node $NODE is $state; resuming it"
          SLURM_CONF=$CONF scontrol update nodename="$NODE" state=resume || true
          resumed=1
        fi ;;
    esac
    sleep 1
  done
  echo "slurm-dev: error: node $NODE is not idle after 90 s (state '${state:-?}')" >&2
  SLURM_CONF=$CONF sinfo -R >&2 || true
  die_log "see the slurmd log" "$DEV_DIR/log/slurmd.log"
}

cmd_start() {
  install -d -m 0755 "$DEV_DIR" "$DEV_DIR/etc" "$DEV_DIR/log" "$DEV_DIR/run"
  install_packages
  install -d -m 0700 "$DEV_DIR/state" "$DEV_DIR/spool"
  touch "$MARKER"
  echo "$ACCOUNTING" >"$DEV_DIR/accounting"
  write_slurm_conf
  link_etc_conf
  start_munge
  if [ "$ACCOUNTING" = dbd ]; then
    start_mysql
    start_slurmdbd
  fi
  start_slurmctld
  start_slurmd
  wait_node_ready
  SLURM_CONF=$CONF sinfo
  echo
  echo "export SLURM_CONF=$CONF"
}

# --- stop ---

# the slurmstepds of this dev cluster: they hold this cluster's slurmd log open (their environ
# is no help: slurmstepd writes its process title over it)
our_stepds() {
  local pid
  for pid in $(pgrep -x slurmstepd || true); do
    find "/proc/$pid/fd" -maxdepth 1 -lname "$DEV_DIR/log/slurmd.log" 2>/dev/null | grep -q . \
      && echo "$pid"
  done
  return 0
}

# KILL a process and all its descendants (children first found, then killed top down)
kill_tree() {
  local pid=$1 child
  local children
  children=$(pgrep -P "$pid" || true)
  kill -STOP "$pid" 2>/dev/null || true
  for child in $children; do kill_tree "$child"; done
  kill -KILL "$pid" 2>/dev/null || true
}

# TERM a daemon by its pid file and wait for that pid to end (some remove their pid file before
# they exit); KILL it after 30 s
STOPPED_PIDS=()
stop_daemon() {
  local name=$1 file=$2 comm=$3 pid i
  pid=$(live_pid "$file" "$comm")
  [ -n "$pid" ] || return 0
  STOPPED_PIDS+=("$pid:$comm")
  kill -TERM "$pid" 2>/dev/null || true
  for i in $(seq 300); do
    pid_runs "$pid" "$comm" || { say "stopped $name (pid $pid)"; return; }
    sleep 0.1
  done
  kill -KILL "$pid" 2>/dev/null || true
  say "killed $name (pid $pid) after 30 s"
}

cmd_stop() {
  local purge=0
  [ "${1:-}" = "--purge" ] && purge=1
  if [ $# -gt 1 ] || { [ $# -eq 1 ] && [ $purge -eq 0 ]; }; then die "usage: $0 stop [--purge]"; fi
  if [ ! -e "$MARKER" ]; then
    say "no dev cluster in $DEV_DIR"
  else
    # cancel this dev cluster's jobs so that no slurmstepd or job process outlives it
    if [ -n "$(live_pid "$SLURMCTLD_PID" slurmctld)" ]; then
      local jobs
      jobs=$(SLURM_CONF=$CONF squeue -h -o %A 2>/dev/null | tr '\n' ' ')
      if [ -n "${jobs// /}" ]; then
        say "cancelling jobs $jobs"
        # shellcheck disable=SC2086
        SLURM_CONF=$CONF scancel $jobs 2>/dev/null || true
      fi
    fi
    # their slurmstepds end within KillWait; without a slurmd they cannot be told to, see below
    local i
    for i in $(seq 30); do
      [ -z "$(our_stepds)" ] || [ -z "$(live_pid "$SLURMD_PID" slurmd)" ] && break
      sleep 0.5
    done
    stop_daemon slurmd "$SLURMD_PID" slurmd
    stop_daemon slurmctld "$SLURMCTLD_PID" slurmctld
    stop_daemon slurmdbd "$SLURMDBD_PID" slurmdbd
    stop_daemon mariadbd "$MYSQLD_PID" mariadbd
    stop_daemon munged "$MUNGED_PID" munged
    # leftovers of a slurmstepd whose slurmd was gone: kill them (and their job processes)
    local pid
    for pid in $(our_stepds); do
      say "killing leftover slurmstepd $pid"
      kill_tree "$pid"
    done
  fi
  if ((purge)); then
    if [ -L "$ETC_CONF" ] && [ "$(readlink "$ETC_CONF")" = "$CONF" ]; then
      rm "$ETC_CONF"
      say "removed the symlink $ETC_CONF"
    fi
    if [ -e "$MARKER" ]; then
      rm -rf "$DEV_DIR"
      say "removed $DEV_DIR"
    elif [ -e "$DEV_DIR" ]; then
      die "$DEV_DIR has no $(basename "$MARKER") marker: not removing it"
    fi
  fi
  # what is still running of this cluster
  local left="" f
  sleep 0.5
  for f in "${STOPPED_PIDS[@]}"; do
    pid_runs "${f%%:*}" "${f##*:}" && left+=" ${f##*:} (pid ${f%%:*})"
  done
  [ -z "$(our_stepds)" ] || left+=" slurmstepd"
  [ -z "$left" ] || die "still running:$left"
  return 0
}

cmd_status() {
  local f pid rc=0 mode=unknown
  [ -r "$DEV_DIR/accounting" ] && mode=$(cat "$DEV_DIR/accounting")
  echo "dev folder: $DEV_DIR  (accounting at the last start: $mode)"
  echo "config:     $CONF"
  for f in "$MUNGED_PID:munged" "$MYSQLD_PID:mariadbd" "$SLURMDBD_PID:slurmdbd" \
    "$SLURMCTLD_PID:slurmctld" "$SLURMD_PID:slurmd"; do
    pid=$(live_pid "${f%%:*}" "${f##*:}")
    if [ -n "$pid" ]; then
      printf '%-10s running (pid %s)\n' "${f##*:}" "$pid"
    else
      printf '%-10s not running\n' "${f##*:}"
    fi
  done
  munge_works && echo "munge:     answers" || echo "munge:     does not answer"
  if [ -n "$(live_pid "$SLURMCTLD_PID" slurmctld)" ] \
    && SLURM_CONF=$CONF scontrol ping 2>/dev/null | grep -q 'is UP'; then
    echo
    SLURM_CONF=$CONF sinfo
    echo
    SLURM_CONF=$CONF squeue
  else
    echo "this dev folder's slurmctld does not run or answer"
    rc=1
  fi
  return $rc
}

case "${1:-}" in
  start) shift; [ $# -eq 0 ] || die "usage: $0 start"; cmd_start ;;
  stop) shift; cmd_stop "$@" ;;
  status) shift; cmd_status ;;
  *) echo "usage: $0 start | stop [--purge] | status" >&2; exit 2 ;;
esac
