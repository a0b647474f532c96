#!/bin/bash
# The nightly on a real Slurm (scripts/slurm/nightly.sbatch and submit.sh, docs/farm.md): the
# test starts a one-node cluster on loopback, every file of it under the test's directory
# (munged with its own key, socket, pid, seed and log; slurmctld and slurmd with a slurm.conf
# written here, ports picked free; nothing read from or written to /etc/slurm, /etc/munge or
# /run/munge), and nginx as the shared cache as t0014 starts it, then submits the nightly with
# scripts/slurm/submit.sh: a 4-task array (SLURM_ARRAY_TASK_ID -> kiln build --shard I/4
# --remote-upload, each task its own OUT and local cache, two at a time on the node's 2 CPUs)
# and the assemble job afterok on it. It checks:
#   - every task completed, and shard I baked exactly what kiln plan --shards 4 gives shard I
#     (the blending pair hi/lo together), uploading each entry once (PUTs in nginx's log);
#   - the assemble job started after every task ended, baked nothing, took every volume from
#     the shared cache, sent no PUT, and its OUT is byte for byte a one-machine build's;
#   - a shard that fails (a bad kiln argument) keeps the assemble job from ever running
#     (afterok, --kill-on-invalid-dep) and submit.sh --wait says so (exit 1);
#   - an array that is not 0-(N-1) is refused by every task, with the reason;
#   - an assemble build that has to bake (another salt: nothing in the cache) names what it
#     baked and exits 1.
# The world is lib.sh's small one (a, b, c and the blending pair: four units, one a shard),
# not the sample world: the sample world's four volumes blend into one unit, so one task would
# bake all of it (about 150 s on 2 cores, plus as much for the one-machine reference) while
# three bake nothing. KILN_SLURM_WORLD=sample runs it anyway (7 min 23 s on 2 loaded cores).
# Skips (exit 77) with the reason where munge, Slurm or nginx is not installed or will not start.
# Every daemon it started is stopped when it ends, pass or fail: jobs cancelled, slurmd,
# slurmctld, munged and nginx killed by their process ids, and any process still holding a
# file of the test's directory (a job step) killed.
. "$(dirname "$0")/lib.sh"

skip() { echo "SKIP: $*" >&2; exit 77; }
SRC=${KILN_SOURCE_DIR:-$HERE/../..}
tool() { command -v "$1" 2> /dev/null || { [ -x "/usr/sbin/$1" ] && echo "/usr/sbin/$1"; } || true; }
for t in munged munge unmunge slurmctld slurmd sbatch squeue scontrol scancel sinfo; do
	[ -n "$(tool $t)" ] || skip "$t is not installed (Debian munge, slurm-wlm: scripts/install-deps.sh installs them)"
done
NGINX=${KILN_NGINX:-$(command -v nginx || echo /usr/sbin/nginx)}
[ -x "$NGINX" ] || skip "nginx is not installed (Debian nginx-light; scripts/install-deps.sh installs it)"

# nothing of an enclosing Slurm job or of the system's configuration reaches this cluster
for v in $(env | grep -o '^\(SLURM\|SBATCH\|SALLOC\|SRUN\)_[A-Za-z0-9_]*' || true); do unset "$v"; done
export no_proxy=127.0.0.1,localhost NO_PROXY=127.0.0.1,localhost
# munged wants every directory above its socket searchable by all (mktemp -d made this 0700)
chmod 755 "$TMP"
MUNGE=$TMP/munge SL=$TMP/slurm SRV=$TMP/srv
mkdir -p "$MUNGE/run" "$MUNGE/lib" "$MUNGE/log" "$SL/state" "$SL/spool" "$SL/log" "$SL/tmp" \
	"$SRV/store" "$SRV/tmp" "$TMP/jobtmp"
chmod 755 "$MUNGE" "$MUNGE/run"
chmod 700 "$MUNGE/lib" "$MUNGE/log"
export SLURM_CONF=$SL/slurm.conf TMPDIR=$TMP/jobtmp
MUNGED_PID='' CTLD_PID='' SLURMD_PID='' NGINX_PID=''

stop_pid()
{
	local pid=$1 i
	[ -n "$pid" ] || return 0
	kill "$pid" 2> /dev/null || return 0
	for i in $(seq 50); do kill -0 "$pid" 2> /dev/null || break; sleep 0.1; done
	kill -9 "$pid" 2> /dev/null || true
	wait "$pid" 2> /dev/null || true
}

# processes other than this shell with a file, a cwd or a root under $TMP: job steps
# (slurmstepd and what it ran) a failed test left behind. Nothing else has files in a fresh
# mktemp directory.
stragglers()
{
	local self=$BASHPID
	# from /, so that the pipeline's own processes have no cwd under $TMP
	(cd / && find /proc/[0-9]*/cwd /proc/[0-9]*/fd -maxdepth 1 -lname "$TMP/*" 2> /dev/null |
		cut -d/ -f3 | sort -u | grep -v -x -e "$$" -e "$self") || true
}

stop_all()
{
	if [ -n "$CTLD_PID" ] && kill -0 "$CTLD_PID" 2> /dev/null; then
		scancel --quiet -u "$(id -un)" 2> /dev/null || true
		local i
		for i in $(seq 100); do
			[ -z "$(squeue -h -o %i 2> /dev/null)" ] && break
			sleep 0.1
		done
	fi
	stop_pid "$SLURMD_PID"
	SLURMD_PID=
	stop_pid "$CTLD_PID"
	CTLD_PID=
	stop_pid "$MUNGED_PID"
	MUNGED_PID=
	stop_pid "$NGINX_PID"
	NGINX_PID=
	local left
	left=$(stragglers)
	if [ -n "$left" ]; then
		echo "t0025: killing processes left in the test's directory: $(ps -o pid=,comm= -p "$(echo $left | tr ' ' ,)" | tr -s ' \n' ' ')" >&2
		kill -9 $left 2> /dev/null || true
	fi
}
# set +e: under set -e the (exit) that hands lib.sh's at_exit the status would end the trap
trap 'rc_=$?; set +e; stop_all; (exit $rc_); at_exit' EXIT
trap 'exit 130' INT
trap 'exit 143' TERM

free_port()
{
	local p
	while :; do
		p=$((20000 + RANDOM % 40000))
		[ "$p" != "${1:-}" ] && [ "$p" != "${2:-}" ] || continue
		(exec 3<> "/dev/tcp/127.0.0.1/$p") 2> /dev/null || { echo $p; return; }
	done
}
up() { (exec 3<> "/dev/tcp/127.0.0.1/$1") 2> /dev/null; }
logtail() { [ -s "$1" ] && tail -n 4 "$1" | tr '\n' ' ' || echo "(no log)"; }

# ---- munge: its own key, socket, pid, seed and log ----
dd if=/dev/urandom of="$MUNGE/munge.key" bs=1024 count=1 status=none
chmod 400 "$MUNGE/munge.key"
SOCK=$MUNGE/run/munge.socket
"$(tool munged)" --foreground --key-file="$MUNGE/munge.key" --socket="$SOCK" \
	--pid-file="$MUNGE/run/munged.pid" --seed-file="$MUNGE/lib/munged.seed" \
	--log-file="$MUNGE/log/munged.log" > "$MUNGE/log/stdout" 2>&1 &
MUNGED_PID=$!
for i in $(seq 100); do
	[ -S "$SOCK" ] && break
	kill -0 "$MUNGED_PID" 2> /dev/null || break
	sleep 0.05
done
munge -n -S "$SOCK" 2> "$MUNGE/log/client" | unmunge -S "$SOCK" > /dev/null 2>> "$MUNGE/log/client" ||
	skip "munged will not run here: $(logtail "$MUNGE/log/stdout") $(logtail "$MUNGE/log/client")"

# ---- slurmctld and slurmd on loopback ports picked free ----
me=$(id -un)
start_slurm()
{
	local ctld_port slurmd_port i
	ctld_port=$(free_port)
	slurmd_port=$(free_port "$ctld_port")
	cat > "$SLURM_CONF" <<CONF
# written by tests/scenario/t0025-slurm.sh: a one-node cluster, every path under $TMP
ClusterName=kilntest
SlurmctldHost=localhost
SlurmctldPort=$ctld_port
SlurmdPort=$slurmd_port
SlurmUser=$me
SlurmdUser=$me
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$SOCK
StateSaveLocation=$SL/state
SlurmdSpoolDir=$SL/spool
SlurmctldPidFile=$SL/slurmctld.pid
SlurmdPidFile=$SL/slurmd.pid
SlurmctldLogFile=$SL/log/slurmctld.log
SlurmdLogFile=$SL/log/slurmd.log
PlugStackConfig=$SL/plugstack.conf
TmpFS=$SL/tmp
MailProg=/bin/true
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
SchedulerType=sched/builtin
SwitchType=switch/none
MpiDefault=none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
ReturnToService=2
SlurmdParameters=config_overrides
InactiveLimit=0
KillWait=5
MinJobAge=600
NodeName=localhost NodeAddr=127.0.0.1 CPUs=2 RealMemory=1 State=UNKNOWN
PartitionName=kiln Nodes=localhost Default=YES MaxTime=INFINITE State=UP
CONF
	: > "$SL/plugstack.conf"
	"$(tool slurmctld)" -D -f "$SLURM_CONF" > "$SL/log/slurmctld.out" 2>&1 &
	CTLD_PID=$!
	"$(tool slurmd)" -D -N localhost -f "$SLURM_CONF" > "$SL/log/slurmd.out" 2>&1 &
	SLURMD_PID=$!
	for i in $(seq 300); do
		[ "$(sinfo -h -n localhost -o %T 2> /dev/null)" = idle ] && return 0
		kill -0 "$CTLD_PID" 2> /dev/null && kill -0 "$SLURMD_PID" 2> /dev/null || break
		sleep 0.1
	done
	return 1
}
tries=0
until start_slurm; do
	why="slurmctld: $(logtail "$SL/log/slurmctld.out") slurmd: $(logtail "$SL/log/slurmd.out")"
	stop_pid "$SLURMD_PID"
	stop_pid "$CTLD_PID"
	SLURMD_PID='' CTLD_PID=''
	tries=$((tries + 1))
	[ $tries -lt 3 ] || skip "a one-node Slurm will not start here (3 tries): $why"
	rm -rf "$SL/state"/* "$SL/spool"/*
done

# ---- nginx, the shared cache (as t0014 starts it) ----
start_nginx()
{
	local tries=0 port i
	while :; do
		port=$(free_port)
		cat > "$SRV/nginx.conf" <<CONF
daemon off;
master_process off;
worker_processes 1;
pid $SRV/nginx.pid;
error_log $SRV/error.log warn;
events { worker_connections 64; }
http {
	log_format kiln '\$request_method \$uri \$status';
	access_log $SRV/access.log kiln;
	client_body_temp_path $SRV/tmp/body;
	proxy_temp_path $SRV/tmp/proxy;
	fastcgi_temp_path $SRV/tmp/fastcgi;
	uwsgi_temp_path $SRV/tmp/uwsgi;
	scgi_temp_path $SRV/tmp/scgi;
	client_max_body_size 0;
	server {
		listen 127.0.0.1:$port;
		root $SRV/store;
		location / {
			dav_methods PUT;
			create_full_put_path on;
			dav_access user:rw group:r all:r;
		}
	}
}
CONF
		"$NGINX" -p "$SRV" -c "$SRV/nginx.conf" -e "$SRV/error.log" 2>> "$SRV/error.log" &
		NGINX_PID=$!
		for i in $(seq 100); do
			if up "$port"; then
				URL=http://127.0.0.1:$port/kiln
				return 0
			fi
			kill -0 "$NGINX_PID" 2> /dev/null || break
			sleep 0.05
		done
		stop_pid "$NGINX_PID"
		NGINX_PID=
		tries=$((tries + 1))
		[ $tries -lt 5 ] || skip "nginx ($NGINX) cannot serve on 127.0.0.1 here: $(logtail "$SRV/error.log")"
	done
}
start_nginx
count() { grep -c "^$1 ${2:-}" "$SRV/access.log" || true; }

# ---- the world, its one-machine reference and its plan ----
mkdir -p "$TMP/proj"
cd "$TMP/proj"
touch kiln.project
if [ "${KILN_SLURM_WORLD:-small}" = sample ]; then
	cp -a "$SRC/manifests/." .
	WAD=forest/forest.wad.json
	WAIT_S=${KILN_SLURM_TIMEOUT:-1800}
else
	make_world
	add_blended_pair
	WAD=world.wad.json
	WAIT_S=${KILN_SLURM_TIMEOUT:-600}
fi
build_ok -o "$TMP/ref" "$WAD"
rm -rf "$TMP/ref/.kiln"
kiln plan --shards 4 --json "$WAD" > "$TMP/plan.json" 2> "$TMP/stderr" || fail "kiln plan: $(cat "$TMP/stderr")"
python3 - "$TMP/plan.json" "$TMP" "${KILN_SLURM_WORLD:-small}" <<'PY'
import json, sys
plan = json.load(open(sys.argv[1]))
jobs = {j["volume"]: j for j in plan["jobs"]}
for s in range(4):
    open("%s/shard%d" % (sys.argv[2], s), "w").write(
        "".join(v + "\n" for v in sorted(jobs) if jobs[v]["shard"] == s))
open(sys.argv[2] + "/all", "w").write("".join(v + "\n" for v in sorted(jobs)))
if sys.argv[3] == "small":
    assert jobs["w/lo"]["shard"] == jobs["w/hi"]["shard"], "the blending pair is split"
    assert len({j["shard"] for j in jobs.values()}) == 4, "a shard of the small world got nothing"
PY
ALL=$(cat "$TMP/all")
NVOL=$(wc -l < "$TMP/all")

# ---- the tools refuse what they cannot do, before anything runs ----
rc=0
"$SRC/scripts/slurm/submit.sh" --shards 4 "$WAD" > /dev/null 2> "$TMP/stderr" || rc=$?
[ $rc = 2 ] && grep -q 'no shared cache' "$TMP/stderr" || fail "submit.sh without a cache: exit $rc, $(cat "$TMP/stderr")"
rc=0
KILN_REMOTE_CACHE=$URL KILN=$KILN_BIN bash "$SRC/scripts/slurm/nightly.sbatch" "$WAD" 2> "$TMP/stderr" || rc=$?
[ $rc = 2 ] && grep -q 'not a task of a job array' "$TMP/stderr" ||
	fail "nightly.sbatch outside an array: exit $rc, $(cat "$TMP/stderr")"

# job_field JOB FIELD: the field of every task of JOB (scontrol keeps finished jobs MinJobAge s)
job_field() { scontrol -o show job "$1" | grep -o " $2=[^ ]*" | cut -d= -f2- | sort; }
wait_gone()
{
	local i
	for i in $(seq $((WAIT_S * 2))); do
		[ -z "$(squeue -h -j "$1" -o %i 2> /dev/null)" ] && return 0
		sleep 0.5
	done
	fail "job $1 still queued after ${WAIT_S} s: $(squeue -j "$1" 2>&1 | tr '\n' ' ')"
}

# ---- an array that is not 0-(N-1) is refused by each of its tasks ----
bad=$(sbatch --parsable --array=1-2 --output="$TMP/bad-%a.log" \
	--export=ALL,KILN=$KILN_BIN,KILN_REMOTE_CACHE=$URL "$SRC/scripts/slurm/nightly.sbatch" "$WAD") ||
	fail "sbatch refused a job: $(logtail "$SL/log/slurmctld.log")"
wait_gone "$bad"
[ "$(job_field "$bad" JobState | uniq)" = FAILED ] || fail "tasks of --array=1-2 did not fail: $(job_field "$bad" JobState)"
for a in 1 2; do
	grep -q 'shards need --array=0-1' "$TMP/bad-$a.log" || fail "task $a of --array=1-2 did not say why: $(cat "$TMP/bad-$a.log")"
done

# ---- the nightly: 4 shards, then the assemble job ----
export KILN_SHARD_ROOT=$TMP/nodes KILN_SLURM_POLL=0.5
rc=0
# in the background, so that a signal to the test stops it at once (bash runs a trap only
# once its foreground command is done)
timeout "$((WAIT_S + 60))" "$SRC/scripts/slurm/submit.sh" --shards 4 --remote-cache "$URL" --kiln "$KILN_BIN" \
	--out "$TMP/assembled" --logs "$TMP/logs" --wait "$WAD" > "$TMP/ids" 2> "$TMP/submit.err" &
wait $! || rc=$?
read -r A B < "$TMP/ids" || fail "submit.sh printed no job ids: $(cat "$TMP/submit.err")"
[ $rc = 0 ] || { cat "$TMP/submit.err" "$TMP"/logs/*.log >&2; fail "submit.sh --wait exited $rc"; }
grep -q "$NVOL volumes in 4 shards" "$TMP/submit.err" || fail "submit.sh did not report the plan: $(cat "$TMP/submit.err")"
[ "$(job_field "$A" ArrayTaskId | tr '\n' ' ')" = "0 1 2 3 " ] || fail "array $A: tasks $(job_field "$A" ArrayTaskId)"
[ "$(job_field "$A" JobState | uniq)" = COMPLETED ] || fail "array $A: states $(job_field "$A" JobState)"
[ "$(job_field "$A" ExitCode | uniq)" = 0:0 ] || fail "array $A: exit codes $(job_field "$A" ExitCode)"
[ "$(job_field "$B" JobState)" = COMPLETED ] || fail "assemble job $B: $(job_field "$B" JobState)"
# the assemble job started after every task ended (ISO times sort as strings)
last_end=$(job_field "$A" EndTime | tail -n 1)
start=$(job_field "$B" StartTime)
[[ ! $start < $last_end ]] || fail "assemble started at $start, before the last shard ended at $last_end"

for s in 0 1 2 3; do
	ev=$TMP/logs/shard-$A-$s.json
	check_exist "$ev" "$TMP/nodes/shard-$s-of-4"
	cat "$ev" >> "$ALL_EVENTS"
	cp "$ev" "$EVENTS"
	got=$(events_of started)
	[ "$got" = "$(sed '/^$/d' "$TMP/shard$s")" ] ||
		fail "task $s baked [$(echo $got)], kiln plan's shard $s is [$(echo $(cat "$TMP/shard$s"))]"
	n=$(echo "$got" | sed '/^$/d' | wc -l)
	up_n=$(grep '^{"event":"done"' "$ev" | grep -o '"uploaded":[0-9]*' | cut -d: -f2)
	[ "$up_n" = "$n" ] || fail "task $s baked $n volumes and uploaded $up_n"
	# its own node: only its entries in its local cache
	[ "$(ls "$TMP/nodes/shard-$s-of-4/.kiln/cache/ac" 2> /dev/null | wc -l)" = "$n" ] ||
		fail "task $s's local cache holds other entries than its $n"
	grep -q "shard $s/4: baked $n" "$TMP/logs/shard-${A}_$s.log" || fail "task $s's log: $(cat "$TMP/logs/shard-${A}_$s.log")"
done
[ "$(ls "$SRV/store/kiln/ac" | wc -l)" = "$NVOL" ] || fail "the server holds $(ls "$SRV/store/kiln/ac" | wc -l) records, not $NVOL"
[ "$(count PUT /kiln/ac/)" = "$NVOL" ] || fail "expected $NVOL PUTs of records (each entry once), got $(count PUT /kiln/ac/)"

ev=$TMP/logs/assemble-$B.json
check_exist "$ev"
cat "$ev" >> "$ALL_EVENTS"
cp "$ev" "$EVENTS"
check_rebaked
check_cached $ALL
grep '^{"event":"done"' "$ev" | grep -q "\"hits\":$NVOL," || fail "assemble: not every volume from the server: $(grep '"done"' "$ev")"
grep '^{"event":"done"' "$ev" | grep -q '"puts":0,' || fail "the assemble job sent PUTs: $(grep '"done"' "$ev")"
grep -q 'assemble: baked 0' "$TMP/logs/assemble-$B.log" || fail "assemble log: $(cat "$TMP/logs/assemble-$B.log")"
cmp_tree "$TMP/ref" "$TMP/assembled"

# ---- a shard that fails keeps the assemble job from running ----
rc=0
KILN_BUILD_ARGS=--no-such-option timeout "$((WAIT_S + 60))" "$SRC/scripts/slurm/submit.sh" --shards 4 \
	--remote-cache "$URL" --kiln "$KILN_BIN" --out "$TMP/never" --logs "$TMP/logs2" --wait "$WAD" \
	> "$TMP/ids2" 2> "$TMP/submit2.err" &
wait $! || rc=$?
read -r A2 B2 < "$TMP/ids2" || fail "submit.sh printed no job ids: $(cat "$TMP/submit2.err")"
[ $rc = 1 ] || fail "submit.sh --wait after failed shards exited $rc, expected 1: $(cat "$TMP/submit2.err")"
[ "$(job_field "$A2" JobState | uniq)" = FAILED ] || fail "array $A2: states $(job_field "$A2" JobState)"
[ "$(job_field "$A2" ExitCode | uniq)" = 2:0 ] || fail "array $A2: exit codes $(job_field "$A2" ExitCode)"
st=$(job_field "$B2" JobState)
[ "$st" = CANCELLED ] || fail "the assemble job after failed shards is $st, expected CANCELLED"
check_not_exist "$TMP/never" "$TMP/logs2/assemble-$B2.json"
grep -q "ended CANCELLED" "$TMP/submit2.err" || fail "submit.sh did not say the assemble job never ran: $(cat "$TMP/submit2.err")"

# ---- an assemble build that has to bake says what and fails (it bakes the world: not for
# the sample world) ----
if [ "${KILN_SLURM_WORLD:-small}" != sample ]; then
	rc=0
	KILN_REMOTE_CACHE=$URL KILN=$KILN_BIN KILN_OUT=$TMP/salted KILN_BUILD_ARGS="--cache-salt another" \
		bash "$SRC/scripts/slurm/nightly.sbatch" --assemble "$WAD" 2> "$TMP/stderr" || rc=$?
	[ $rc = 1 ] || fail "an assemble that baked exited $rc, expected 1: $(cat "$TMP/stderr")"
	grep -q "the assemble build baked $NVOL volume(s)" "$TMP/stderr" || fail "no word of the bakes: $(cat "$TMP/stderr")"
	cmp_tree "$TMP/ref" "$TMP/salted"
fi

stop_all
[ -z "$(stragglers)" ] || fail "processes left behind: $(stragglers)"
echo ok
