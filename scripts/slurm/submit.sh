#!/bin/bash
# submit.sh - submits kiln's nightly to Slurm (docs/farm.md, "Slurm"): a job array of N shards
# (scripts/slurm/nightly.sbatch, SLURM_ARRAY_TASK_ID -> kiln build --shard I/N, each uploading
# to the shared cache), then the assemble job, afterok on the whole array, that builds the full
# OUT from the cache and bakes nothing.
#
#   scripts/slurm/submit.sh --shards 4 --remote-cache http://cache:8080/kiln [OPTIONS] WAD... [-- SBATCH_ARGS...]
#
#   --shards N           shards, one array task each (default 4)
#   --remote-cache URL   the shared cache (default: $KILN_REMOTE_CACHE)
#   --project DIR        the checkout, at this path on every node (default: the current
#                        directory); WADs are relative to it
#   --kiln PATH          the kiln binary every node runs (default: $KILN, else kiln on PATH)
#   --out DIR            the assembled OUT (default: out in the project)
#   --logs DIR           Slurm's output files and each build's --json events (default:
#                        kiln-nightly-logs in the project)
#   --wait               wait for the assemble job; exit 0 when it completed, 1 when it failed
#                        or never ran (a shard failed: afterok cancels it)
#   -- SBATCH_ARGS...    more sbatch options for both jobs (--partition, --account, --time,
#                        --exclusive, ...); sbatch's SBATCH_* variables work as well
#
# Before submitting, it runs kiln plan --shards N here, so a broken manifest fails now, not
# on the farm, and says how many shards get work. Prints "<array job id> <assemble job id>" on
# stdout; progress on stderr. Exit 2 for a bad command line, kiln plan's code when the world
# does not load, 4 when sbatch refuses.
set -euo pipefail
me=submit.sh
die() { echo "$me: $*" >&2; exit 2; }
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
script=$here/nightly.sbatch

shards=4 url=${KILN_REMOTE_CACHE:-} project=$PWD kiln=${KILN:-kiln} out="" logs="" wait=0
wads=() sbatch_args=()
while [ $# -gt 0 ]; do
	case $1 in
	--shards | --remote-cache | --project | --kiln | --out | --logs)
		[ $# -ge 2 ] || die "$1 needs a value"
		case $1 in
		--shards) shards=$2 ;;
		--remote-cache) url=$2 ;;
		--project) project=$2 ;;
		--kiln) kiln=$2 ;;
		--out) out=$2 ;;
		--logs) logs=$2 ;;
		esac
		shift 2 ;;
	--wait) wait=1; shift ;;
	--) shift; sbatch_args=("$@"); break ;;
	-h | --help) sed -n '2,/^set -euo/p' "$0" | sed '$d; s/^# \{0,1\}//'; exit 0 ;;
	-*) die "unknown option '$1' (--help lists them)" ;;
	*) wads+=("$1"); shift ;;
	esac
done
[ ${#wads[@]} -gt 0 ] || die "no WAD given (usage: $me --shards N --remote-cache URL WAD...)"
[[ $shards =~ ^[1-9][0-9]*$ ]] && [ "$shards" -le 65536 ] || die "--shards needs a number from 1 to 65536, got '$shards'"
[ -n "$url" ] || die "no shared cache: give --remote-cache URL or set KILN_REMOTE_CACHE (docs/farm.md)"
[[ $url =~ ^https?:// ]] || die "--remote-cache needs an http:// or https:// URL, got '$url'"
command -v sbatch > /dev/null || die "sbatch not found: run this on a Slurm submit host"
[ -d "$project" ] || die "project directory '$project' does not exist"
project=$(cd "$project" && pwd)
kiln_path=$(command -v "$kiln") || die "kiln binary '$kiln' not found (give --kiln PATH)"
kiln=$(cd "$(dirname "$kiln_path")" && pwd)/$(basename "$kiln_path")
logs=${logs:-$project/kiln-nightly-logs}
mkdir -p "$logs" || die "cannot create the log directory $logs"
logs=$(cd "$logs" && pwd)

# the world loads, and how its volumes fall into the shards
plan=$(cd "$project" && "$kiln" plan --shards "$shards" --json "${wads[@]}") || {
	rc=$?
	echo "$me: kiln plan failed (exit $rc): nothing submitted" >&2
	exit $rc
}
vols=$(grep -o '"shard":[0-9]*' <<< "$plan" | wc -l)
busy=$(grep -o '"shard":[0-9]*' <<< "$plan" | sort -u | wc -l)
echo "$me: $vols volumes in $shards shards, $busy of them with work (kiln plan --shards $shards)" >&2
[ "$busy" = "$shards" ] ||
	echo "$me: note: $((shards - busy)) shard(s) get nothing: volumes that blend together go to one shard" >&2

export KILN=$kiln KILN_REMOTE_CACHE=$url KILN_PROJECT=$project KILN_SHARDS=$shards KILN_EVENTS_DIR=$logs
[ -z "$out" ] || export KILN_OUT=$out

submit()
{
	local id
	id=$(cd "$project" && sbatch --parsable "$@") || {
		echo "$me: sbatch $* failed" >&2
		exit 4
	}
	echo "${id%%;*}" # jobid[;cluster]
}
array=$(submit --array=0-$((shards - 1)) --job-name=kiln-nightly --output="$logs/shard-%A_%a.log" \
	${sbatch_args[@]+"${sbatch_args[@]}"} "$script" "${wads[@]}")
assemble=$(submit --dependency=afterok:"$array" --kill-on-invalid-dep=yes --job-name=kiln-assemble \
	--output="$logs/assemble-%j.log" ${sbatch_args[@]+"${sbatch_args[@]}"} "$script" --assemble "${wads[@]}")
echo "$me: submitted shards as array job $array (0-$((shards - 1))), assemble as job $assemble (afterok:$array); logs in $logs" >&2
echo "$array $assemble"
[ $wait = 1 ] || exit 0

# --wait: until the assemble job leaves the queue (KILN_SLURM_POLL seconds between asks)
poll=${KILN_SLURM_POLL:-10}
while [ -n "$(squeue -h -j "$assemble" -o %T 2> /dev/null)" ]; do
	sleep "$poll"
done
state=$(scontrol -o show job "$assemble" 2> /dev/null | grep -o 'JobState=[A-Z_]*' | cut -d= -f2 || true)
state=${state:-UNKNOWN}
if [ "$state" = COMPLETED ]; then
	echo "$me: the nightly completed (assemble job $assemble: $logs/assemble-$assemble.log)" >&2
	exit 0
fi
echo "$me: the assemble job $assemble ended $state (see $logs/assemble-$assemble.log; a shard that failed" \
	"cancels it: $logs/shard-${array}_*.log)" >&2
exit 1
