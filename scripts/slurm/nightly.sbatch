#!/bin/bash
#SBATCH --job-name=kiln-nightly
# nightly.sbatch - kiln's nightly bake on Slurm (docs/farm.md, "Slurm"). Two roles:
#
#   a task of a job array 0..N-1: bakes shard SLURM_ARRAY_TASK_ID of N (kiln build --shard I/N)
#   into its own OUT and uploads what it baked to the shared cache (--remote-upload);
#
#   --assemble, the job submitted with --dependency=afterok:<the array>: builds the whole OUT
#   from the shared cache (read only). It should bake nothing; when it had to bake, it says
#   which volumes and exits 1 (its OUT is still complete and right), unless KILN_ALLOW_BAKES=1.
#
#   sbatch --array=0-3 nightly.sbatch WAD...
#   sbatch --dependency=afterok:<array job id> --kill-on-invalid-dep=yes nightly.sbatch --assemble WAD...
#
# scripts/slurm/submit.sh submits both. WADs are relative to the project directory.
# Environment (sbatch passes the submitting shell's environment to the job by default):
#   KILN_REMOTE_CACHE  the shared cache's URL, http://host:port/prefix (required)
#   KILN               the kiln binary, a path every node can run (default: kiln on PATH)
#   KILN_PROJECT       the checkout to build, on every node at this path (default: the
#                      directory sbatch was run in)
#   KILN_SHARDS        N; by default the array's size, and then the array must be 0-(N-1).
#                      Set it to rerun some shards: KILN_SHARDS=4 sbatch --array=2 ...
#   KILN_SHARD_ROOT    where a shard's OUT goes: KILN_SHARD_ROOT/shard-I-of-N (default
#                      ${TMPDIR:-/tmp}/kiln-nightly/<project>-<hash of its path>, node-local;
#                      kept, so its local cache serves that node the next night)
#   KILN_OUT           the assembled OUT (default: out in the project)
#   KILN_BUILD_ARGS    more kiln build arguments for both roles, split on whitespace
#                      (-j 2, --cache-salt 2024-06, --remote-timeout 120, ...)
#   KILN_EVENTS_DIR    when set, each build's --json events are kept there as
#                      shard-<array job>-<I>.json and assemble-<job>.json (farm dashboards)
#   KILN_ALLOW_BAKES=1 the assemble job exits 0 even when it baked something
# Exit status: kiln build's (0, 1 a volume failed, 3 invalid input, 4 I/O, ...); 2 for a bad
# setting of this script; the assemble job 1 when it baked and KILN_ALLOW_BAKES is not 1.
set -euo pipefail

me=nightly.sbatch
die() { echo "$me: $*" >&2; exit 2; }

role=shard
if [ "${1:-}" = --assemble ]; then
	role=assemble
	shift
fi
[ $# -gt 0 ] || die "no WAD given (usage: sbatch --array=0-3 $me WAD..., or $me --assemble WAD...)"
url=${KILN_REMOTE_CACHE:-}
[ -n "$url" ] || die "KILN_REMOTE_CACHE is not set: the shared cache's URL (http://host:port/prefix, docs/farm.md)"
kiln=${KILN:-kiln}
command -v "$kiln" > /dev/null || die "kiln binary '$kiln' not found on $(hostname) (set KILN to a path every node can run)"
project=${KILN_PROJECT:-${SLURM_SUBMIT_DIR:-$PWD}}
cd "$project" 2> /dev/null || die "project directory '$project' does not exist on $(hostname) (set KILN_PROJECT to a checkout every node has)"
# shellcheck disable=SC2206 # split on whitespace, as documented
extra=(${KILN_BUILD_ARGS:-})

events=$(mktemp "${TMPDIR:-/tmp}/kiln-nightly-events.XXXXXX")
trap 'rm -f "$events"' EXIT

# keep_events NAME: the --json events where KILN_EVENTS_DIR says
keep_events()
{
	[ -n "${KILN_EVENTS_DIR:-}" ] || return 0
	mkdir -p "$KILN_EVENTS_DIR" && cp "$events" "$KILN_EVENTS_DIR/$1" ||
		echo "$me: warning: could not keep the events in $KILN_EVENTS_DIR/$1" >&2
}
count_events() { grep -c "^{\"event\":\"$1\"" "$events" || true; }
volumes_of() { grep -o "^{\"event\":\"$1\",\"volume\":\"[^\"]*\"" "$events" | sed 's/.*"volume":"//; s/"$//' | tr '\n' ' '; }
# one field of the done event's remote object (uploaded, hits, bytes_up, ...)
remote_field() { grep '^{"event":"done"' "$events" | grep -o "\"remote\":{.*}" | grep -o "\"$1\":[a-z0-9]*" | cut -d: -f2 || true; }

if [ $role = shard ]; then
	[ -n "${SLURM_ARRAY_TASK_ID:-}" ] ||
		die "not a task of a job array: submit the shards with sbatch --array=0-(N-1) $me WAD... (scripts/slurm/submit.sh does)"
	i=$SLURM_ARRAY_TASK_ID
	if [ -n "${KILN_SHARDS:-}" ]; then
		n=$KILN_SHARDS
		[[ $n =~ ^[1-9][0-9]*$ ]] || die "KILN_SHARDS must be a number of shards, got '$n'"
	else
		n=${SLURM_ARRAY_TASK_COUNT:?}
		min=${SLURM_ARRAY_TASK_MIN:-0} max=${SLURM_ARRAY_TASK_MAX:-$((n - 1))}
		[ "$min" = 0 ] && [ "$max" = $((n - 1)) ] ||
			die "the array is $min-$max ($n tasks): shards need --array=0-$((n - 1)), one task per shard (or set KILN_SHARDS=N to run some of N)"
	fi
	[ "$i" -lt "$n" ] || die "array task $i is not a shard of $n (0 to $((n - 1)))"
	root=${KILN_SHARD_ROOT:-${TMPDIR:-/tmp}/kiln-nightly/$(basename "$PWD")-$(printf %s "$PWD" | cksum | cut -d' ' -f1)}
	out=$root/shard-$i-of-$n
	mkdir -p "$out" || die "cannot create the shard's OUT $out"
	echo "$me: shard $i/$n of $PWD on $(hostname), OUT $out, cache $url" >&2
	rc=0
	"$kiln" build --json --shard "$i/$n" --remote-cache "$url" --remote-upload -o "$out" \
		${extra[@]+"${extra[@]}"} "$@" > "$events" || rc=$?
	keep_events "shard-${SLURM_ARRAY_JOB_ID:-${SLURM_JOB_ID:-0}}-$i.json"
	echo "$me: shard $i/$n: baked $(count_events started), from a cache $(count_events cached)," \
		"failed $(count_events failed), uploaded $(remote_field uploaded), $(remote_field bytes_up) bytes up; kiln exited $rc" >&2
	exit $rc
fi

out=${KILN_OUT:-out}
echo "$me: assembling $PWD on $(hostname) into $out from $url" >&2
rc=0
"$kiln" build --json --remote-cache "$url" -o "$out" ${extra[@]+"${extra[@]}"} "$@" > "$events" || rc=$?
keep_events "assemble-${SLURM_JOB_ID:-0}.json"
baked=$(count_events started)
echo "$me: assemble: baked $baked, from a cache $(count_events cached), failed $(count_events failed);" \
	"remote: $(remote_field hits) of $(remote_field lookups) fetched, $(remote_field bytes_down) bytes down; kiln exited $rc" >&2
[ $rc = 0 ] || exit $rc
if [ "$baked" != 0 ]; then
	echo "$me: the assemble build baked $baked volume(s) the shards should have left in the cache:" \
		"$(volumes_of started)(a shard's upload was refused, or the shards ran another kiln, salt or checkout);" \
		"$out is complete, but the farm did not bake it" >&2
	[ "${KILN_ALLOW_BAKES:-0}" = 1 ] || exit 1
fi
exit 0
