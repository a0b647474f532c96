#!/bin/bash
# The shared cache over HTTP (Bazel's HTTP cache protocol: GET/HEAD/PUT /ac/<key>, /cas/<sha256>;
# docs/farm.md) against a real server this test starts: nginx with WebDAV PUT on a loopback
# port it picks, its config, logs and store under the test's directory. nginx counts every
# request in its access log, so "never PUTs" is counted, not assumed.
#   - a cold farm build (--remote-upload) bakes and uploads every entry, byte for byte what the
#     local cache holds;
#   - a second machine (a copy of the project elsewhere, another OUT, another local cache) builds
#     with zero bakes and the same bytes, read only by default: no PUT, no HEAD;
#   - a read-only client that bakes (a changed setting) still never PUTs;
#   - a poisoned blob and a truncated one on the server are caught by their hashes: a warning
#     each, a local bake, the right bytes; a read-only client leaves them, an uploading one
#     replaces exactly those entries;
#   - a salt (--cache-salt, kiln.project's cache_salt) is another namespace: nothing of the
#     unsalted entries is read, the outputs are the same bytes;
#   - an auth header from KILN_REMOTE_HEADER is sent (nginx refuses without it) and never
#     printed; a URL with a path prefix works;
#   - a server answering 500, a slow one (past --remote-timeout), one killed mid-build and
#     one that drops the connection mid-body (a small Python server) each degrade to local
#     bakes with one warning, exit 0, the right bytes, and nothing uploaded over what they hold.
# Skips (exit 77) with the reason where nginx is not installed or cannot listen on loopback.
. "$(dirname "$0")/lib.sh"

NGINX=${KILN_NGINX:-$(command -v nginx || echo /usr/sbin/nginx)}
skip() { echo "SKIP: $*" >&2; exit 77; }
[ -x "$NGINX" ] || skip "nginx is not installed (Debian nginx-light; scripts/install-deps.sh installs it)"

# libcurl honours the proxy variables, as kiln's users want it to; the test's server is local
export no_proxy=127.0.0.1,localhost NO_PROXY=127.0.0.1,localhost
SRV=$TMP/srv
STORE=$SRV/store
mkdir -p "$STORE" "$SRV/tmp"
NGINX_PID=
PORT=
SECRET=s3cr3t-$$-token

# a loopback port nothing answers on (one that is taken by the time it is bound is retried)
free_port()
{
	local p
	while :; do
		p=$((20000 + RANDOM % 40000))
		(exec 3<> "/dev/tcp/127.0.0.1/$p") 2> /dev/null || { echo $p; return; }
	done
}

# start_nginx [dav|500|slow|hold KEY]: nginx in the foreground (a job of this shell: lib.sh's
# exit trap kills what is left), one process (master_process off, so a SIGKILL takes all of
# it), on $PORT when set, else a free port. slow: every response at 20 bytes/s; hold: only
# GET /ac/KEY's, at 1 byte/s.
start_nginx()
{
	local mode=${1:-dav} extra="" hold=""
	case $mode in
	500) extra='return 500;' ;;
	slow) extra='limit_rate 20;' ;;
	hold) hold="location = /ac/$2 { limit_rate 1; dav_methods PUT; }" ;;
	esac
	local tries=0
	while :; do
		[ -n "$PORT" ] || PORT=$(free_port)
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
		listen 127.0.0.1:$PORT;
		root $STORE;
		location / {
			$extra
			dav_methods PUT;
			create_full_put_path on;
			dav_access user:rw group:r all:r;
		}
		$hold
		# the same store behind a path prefix that wants an Authorization header
		location /auth/ {
			if (\$http_authorization != "Bearer $SECRET") { return 401; }
			alias $STORE/;
			dav_methods PUT;
			create_full_put_path on;
		}
	}
}
CONF
		"$NGINX" -p "$SRV" -c "$SRV/nginx.conf" -e "$SRV/error.log" 2>> "$SRV/error.log" &
		NGINX_PID=$!
		local i
		for i in $(seq 100); do
			if (exec 3<> "/dev/tcp/127.0.0.1/$PORT") 2> /dev/null; then
				URL=http://127.0.0.1:$PORT
				return 0
			fi
			kill -0 "$NGINX_PID" 2> /dev/null || break
			sleep 0.05
		done
		kill "$NGINX_PID" 2> /dev/null || true
		wait "$NGINX_PID" 2> /dev/null || true
		tries=$((tries + 1))
		if [ $tries -ge 5 ]; then
			skip "nginx ($NGINX) cannot serve on 127.0.0.1 here: $( [ -s "$SRV/error.log" ] &&
				tail -n 3 "$SRV/error.log" | tr '\n' ' ' || echo "it exited without a word")"
		fi
		PORT= # taken meanwhile: another
	done
}

stop_nginx()
{
	[ -n "$NGINX_PID" ] || return 0
	kill "$NGINX_PID" 2> /dev/null || true
	wait "$NGINX_PID" 2> /dev/null || true
	NGINX_PID=
}

# requests of one method in the access log so far (with a path prefix: only those)
count() { grep -c "^$1 ${2:-}" "$SRV/access.log" || true; }

# the done event's remote object, one field (grep, not python: python starts slowly on a busy
# machine, and this test asks often)
remote_field()
{
	grep '^{"event":"done"' "$EVENTS" | grep -o "\"remote\":{.*}" | grep -o "\"$1\":[a-z0-9]*" | cut -d: -f2
}

# lib.sh's check_rebaked and check_cached, by grep
volumes_of() { grep -o "^{\"event\":\"$1\",\"volume\":\"[^\"]*\"" "$EVENTS" | sed 's/.*"volume":"//; s/"$//' | sort; }
want_set()
{
	local kind=$1 want got
	shift
	want=$(printf '%s\n' "$@" | sed '/^$/d' | sort)
	got=$(volumes_of "$kind")
	[ "$want" = "$got" ] || fail "$kind: expected [$(echo $want)], got [$(echo $got)]"
}
check_rebaked() { want_set started "$@"; }
check_cached() { want_set cached "$@"; }
want_remote() { local got; got=$(remote_field "$1"); [ "$got" = "$2" ] || fail "remote $1: expected $2, got $got"; }

# warnings about the remote in the last build's stderr
remote_warnings() { grep -c '^kiln: warning: remote cache' "$TMP/stderr" || true; }
want_warnings()
{
	local n
	n=$(remote_warnings)
	[ "$n" = "$1" ] || { cat "$TMP/stderr" >&2; fail "expected $1 remote cache warning(s), got $n"; }
}

# a copy of the project (world and kiln.project, no OUT) at $1: another machine's checkout
machine()
{
	rm -rf "$1"
	mkdir -p "$1"
	cp -a "$TMP/proj/." "$1/"
	rm -rf "$1/out"
}

# the project lives in $TMP/proj (lib.sh's files in $TMP stay out of it)
mkdir -p "$TMP/proj"
cd "$TMP/proj"
touch kiln.project
make_world
# the reference: a local build, no remote
build_ok -o "$TMP/ref" world.wad.json
rm -rf "$TMP/ref/.kiln"
cp "$EVENTS" "$TMP/ref-events"
key_of() { grep -o "^{\"event\":\"started\",\"volume\":\"$1\",\"key\":\"[0-9a-f]*\"" "$TMP/ref-events" | grep -o '[0-9a-f]\{64\}'; }
keys="$(key_of w/a) $(key_of w/b) $(key_of w/c)"
[ "$(echo $keys | wc -w)" = 3 ] || fail "expected 3 keys, got [$keys]"

start_nginx dav

# ---- a cold farm build uploads every entry ----
machine "$TMP/farm"
cd "$TMP/farm"
build_ok --remote-cache "$URL" --remote-upload world.wad.json
check_rebaked w/a w/b w/c
want_remote uploaded 3
want_remote hits 0
want_remote misses 3
want_warnings 0
for k in $keys; do
	check_exist "$STORE/ac/$k"
	cmp -s "$STORE/ac/$k" "out/.kiln/cache/ac/$k" || fail "ac/$k on the server differs from the local record"
	awk 'NR > 1 {print $1}' "$STORE/ac/$k" | while read -r b; do
		cmp -s "$STORE/cas/$b" "out/.kiln/cache/cas/$b" || fail "cas/$b on the server differs"
		[ "$(sha256sum < "$STORE/cas/$b" | cut -c1-64)" = "$b" ] || fail "cas/$b does not hash to its name"
	done
done
[ "$(count PUT /ac/)" = 3 ] || fail "expected 3 PUTs of action records, got $(count PUT /ac/)"
cmp_tree "$TMP/ref" out
# the same farm again: a no-op, no request at all
n0=$(wc -l < "$SRV/access.log")
build_ok --remote-cache "$URL" --remote-upload world.wad.json
check_noop
[ "$(wc -l < "$SRV/access.log")" = "$n0" ] || fail "a no-op build made requests"
# a server that lost its entries (wiped, evicted) is filled again from the farm's local cache
mv "$STORE" "$SRV/store.kept" && mkdir -p "$STORE"
build_ok -o out-again --cache out/.kiln/cache --remote-cache "$URL" --remote-upload world.wad.json
check_cached w/a w/b w/c
want_remote uploaded 3
diff -r "$STORE" "$SRV/store.kept" > /dev/null || fail "the refilled server differs from the first upload"
build_ok -o out-again2 --cache out/.kiln/cache --remote-cache "$URL" --remote-upload world.wad.json
want_remote uploaded 0 # there now: asked (HEAD), never overwritten
rm -rf "$SRV/store.kept" out-again out-again2

# ---- a second machine: another checkout, OUT and local cache; zero bakes, same bytes ----
machine "$TMP/m2"
cd "$TMP/m2"
puts0=$(count PUT) heads0=$(count HEAD)
build_ok -o out2 --cache "$TMP/m2-cache" --remote-cache "$URL" world.wad.json
check_rebaked
check_cached w/a w/b w/c
want_remote hits 3
want_remote bad 0
cmp_tree "$TMP/ref" out2
[ "$(ls "$TMP/m2-cache/ac" | wc -l)" = 3 ] || fail "fetched entries did not land in the local cache"
# read only by default: no PUT, and no HEAD (that is the uploader's question)
[ "$(count PUT)" = "$puts0" ] || fail "a read-only client PUT"
[ "$(count HEAD)" = "$heads0" ] || fail "a read-only client sent HEAD"
# what landed locally serves the next build without the server
rm -rf out2
stop_nginx
build_ok -o out2 --cache "$TMP/m2-cache" --remote-cache "$URL" world.wad.json
check_cached w/a w/b w/c
want_warnings 0
cmp_tree "$TMP/ref" out2
start_nginx dav

# ---- a read-only client that bakes never PUTs (counted in nginx's access log) ----
sed -i 's|"rays": 16|"rays": 20|' world.wad.json
puts0=$(count PUT)
build_ok -o out2 --cache "$TMP/m2-cache" --remote-cache "$URL" world.wad.json
check_rebaked w/a w/b w/c
want_remote misses 3
build_ok -o out3 --cache "$TMP/m3-cache" --remote-cache "$URL" --no-remote-upload world.wad.json
check_rebaked w/a w/b w/c
[ "$(count PUT)" = "$puts0" ] || fail "a read-only client PUT $(( $(count PUT) - puts0 )) times"
sed -i 's|"rays": 20|"rays": 16|' world.wad.json

# ---- a poisoned blob and a truncated one on the server ----
ka=$(key_of w/a)
kb=$(key_of w/b)
blob_a=$(awk '$3 == "kvol" {print $1}' "$STORE/ac/$ka")
blob_b=$(awk '$3 == "sh0.ktx2" {print $1}' "$STORE/ac/$kb")
cp "$STORE/cas/$blob_a" "$TMP/good_a"
f=$STORE/cas/$blob_a
mid=$(( $(stat -c %s "$f") / 2 ))
byte=$(od -An -tu1 -j "$mid" -N1 "$f" | tr -d ' ')
printf "\\x$(printf %02x $((byte ^ 64)))" | dd of="$f" bs=1 seek="$mid" conv=notrunc status=none
cmp -s "$f" "$TMP/good_a" && fail "the poisoning did not change the blob"
truncate -s $(( $(stat -c %s "$STORE/cas/$blob_b") / 2 )) "$STORE/cas/$blob_b"
machine "$TMP/m4"
cd "$TMP/m4"
puts0=$(count PUT)
build_ok --remote-cache "$URL" world.wad.json
check_rebaked w/a w/b
check_cached w/c
grep -q '"event":"started","volume":"w/a".*"cache":"corrupt"' "$EVENTS" || fail "poisoned blob not reported"
grep -q "cas/${blob_a:0:16} (kvol of ac/${ka:0:16}) is not the blob of its hash" "$TMP/stderr" ||
	fail "no warning naming the poisoned blob: $(cat "$TMP/stderr")"
grep -q "cas/${blob_b:0:16} (sh0.ktx2 of ac/${kb:0:16}) is shorter than its record says" "$TMP/stderr" ||
	fail "no warning naming the truncated blob: $(cat "$TMP/stderr")"
want_remote bad 2
want_remote hits 1
cmp_tree "$TMP/ref" out
# nothing wrong landed in the local cache: its blobs all hash to their names
for f in out/.kiln/cache/cas/*; do
	[ "$(sha256sum < "$f" | cut -c1-64)" = "$(basename "$f")" ] || fail "$f does not hash to its name"
done
[ "$(count PUT)" = "$puts0" ] || fail "a read-only client PUT"
cmp -s "$STORE/cas/$blob_a" "$TMP/good_a" && fail "the poisoned blob was replaced by a read-only client"
# an uploading client replaces the two bad entries, and only them
machine "$TMP/m5"
cd "$TMP/m5"
build_ok --remote-cache "$URL" --remote-upload world.wad.json
check_rebaked w/a w/b
cmp -s "$STORE/cas/$blob_a" "$TMP/good_a" || fail "the poisoned blob was not replaced"
for k in $keys; do
	awk 'NR > 1 {print $1}' "$STORE/ac/$k" | while read -r b; do
		[ "$(sha256sum < "$STORE/cas/$b" | cut -c1-64)" = "$b" ] || fail "cas/$b still bad on the server"
	done
done
grep "^PUT " "$SRV/access.log" | tail -n +$((puts0 + 1)) > "$TMP/puts"
grep -v -e "/cas/$blob_a " -e "/cas/$blob_b " -e "/ac/$ka " -e "/ac/$kb " "$TMP/puts" > "$TMP/other_puts" || true
[ ! -s "$TMP/other_puts" ] || fail "PUTs beyond the two bad entries: $(cat "$TMP/other_puts")"
grep -q "/cas/$blob_a " "$TMP/puts" && grep -q "/cas/$blob_b " "$TMP/puts" || fail "bad blobs not uploaded"
cmp_tree "$TMP/ref" out
machine "$TMP/m6"
cd "$TMP/m6"
kiln build --remote-cache "$URL" world.wad.json 2> "$TMP/stderr" || fail "build: $(cat "$TMP/stderr")"
grep -q "^kiln: 3 volumes: 0 up to date, 3 cached, 0 baked" "$TMP/stderr" || fail "m6: $(cat "$TMP/stderr")"
grep -q "^kiln: remote cache $URL/: 3 of 3 fetched, 0 missing, 0 bad; [0-9]* bytes down, 0 up$" "$TMP/stderr" ||
	fail "no remote summary: $(cat "$TMP/stderr")"
cmp_tree "$TMP/ref" out

# ---- a salt is another namespace, from the command line or kiln.project ----
machine "$TMP/m7"
cd "$TMP/m7"
build_ok --remote-cache "$URL" --remote-upload --cache-salt nightly-2 world.wad.json
check_rebaked w/a w/b w/c
want_remote hits 0
want_remote uploaded 3
for k in $keys; do
	[ -e "out/.kiln/cache/ac/$k" ] && fail "a salted entry filed under the bare key"
done
cmp_tree "$TMP/ref" out
machine "$TMP/m8"
cd "$TMP/m8"
printf '{"remote_cache": "%s", "cache_salt": "nightly-2"}\n' "$URL" > kiln.project
build_ok world.wad.json
check_cached w/a w/b w/c
want_remote hits 3
cmp_tree "$TMP/ref" out
# the command line over the project: no remote at all
rm -rf out
build_ok --no-remote-cache world.wad.json
check_rebaked w/a w/b w/c
grep -q '"remote"' "$EVENTS" && fail "--no-remote-cache still used the remote"
# a bad kiln.project is invalid input, named where it is wrong
printf '{"remote_cache": "%s",\n "remote_uplod": true}\n' "$URL" > kiln.project
build_fail 3 world.wad.json
grep -q "kiln.project:2:2: unknown setting 'remote_uplod'" "$TMP/stderr" || fail "bad project: $(cat "$TMP/stderr")"
printf '{"remote_cache": "ftp://x"}\n' > kiln.project
build_fail 3 world.wad.json
grep -q "kiln.project: remote_cache: .*http://" "$TMP/stderr" || fail "bad project URL: $(cat "$TMP/stderr")"
# and a bad URL on the command line is a usage error
build_fail 2 --remote-cache "localhost:8080" world.wad.json

# ---- an auth header from the environment: sent, never printed; a path prefix ----
machine "$TMP/m9"
cd "$TMP/m9"
KILN_REMOTE_HEADER="Authorization: Bearer $SECRET" build_ok --remote-cache "$URL/auth/" world.wad.json
check_cached w/a w/b w/c
[ "$(count GET /auth/ac/)" -ge 3 ] || fail "the prefix was not used"
rm -rf out
build_ok --remote-cache "$URL/auth" world.wad.json # no header: 401, local bakes
check_rebaked w/a w/b w/c
want_warnings 1
grep -q "HTTP 401" "$TMP/stderr" || fail "no 401 in: $(cat "$TMP/stderr")"
rm -rf out
KILN_REMOTE_HEADER="Authorization: Bearer $SECRET" build_ok --remote-cache "http://user:pw-$SECRET@127.0.0.1:1/" world.wad.json
grep -q "$SECRET" "$TMP/stderr" "$EVENTS" && fail "a secret was printed: $(cat "$TMP/stderr")"
KILN_REMOTE_HEADER="no colon here" build_fail 2 --remote-cache "$URL" world.wad.json
grep -q "no colon" "$TMP/stderr" && fail "a bad header's value was printed"

# ---- a server answering 500: one warning, local bakes, exit 0 ----
stop_nginx
start_nginx 500
machine "$TMP/m10"
cd "$TMP/m10"
build_ok --remote-cache "$URL" --remote-upload world.wad.json
check_rebaked w/a w/b w/c
want_warnings 1
grep -q "GET ac/.*: HTTP 500 (3 tries); baking locally for the rest of this build" "$TMP/stderr" ||
	fail "500: $(cat "$TMP/stderr")"
want_remote down true
want_remote requests 3
cmp_tree "$TMP/ref" out

# ---- a slow server: past --remote-timeout, one warning, local bakes ----
stop_nginx
start_nginx slow
machine "$TMP/m11"
cd "$TMP/m11"
t0=$(date +%s)
build_ok --remote-cache "$URL" --remote-timeout 0.5 world.wad.json
check_rebaked w/a w/b w/c
want_warnings 1
grep -q "timed out" "$TMP/stderr" || fail "slow: $(cat "$TMP/stderr")"
[ $(( $(date +%s) - t0 )) -lt 20 ] || fail "a slow server held the build up"
cmp_tree "$TMP/ref" out

# ---- the server killed mid-build: once the first volume's entry is uploaded, while the second
# volume's lookup is held (nginx sends its answer at 1 byte/s), nginx gets SIGKILL ----
stop_nginx
rm -rf "$STORE" && mkdir -p "$STORE"
second=$(grep -o '^{"event":"started","volume":"[^"]*","key":"[0-9a-f]*"' "$TMP/ref-events" | sed -n 2p)
second_key=$(echo "$second" | grep -o '[0-9a-f]\{64\}')
first_vol=$(grep -o '^{"event":"started","volume":"[^"]*"' "$TMP/ref-events" | sed -n 1p | sed 's/.*"volume":"//; s/"$//')
start_nginx hold "$second_key"
machine "$TMP/m12"
cd "$TMP/m12"
n0=$(wc -l < "$SRV/access.log")
( for i in $(seq 3000); do
	tail -n +$((n0 + 1)) "$SRV/access.log" | grep -q "^PUT /ac/" && { sleep 0.2; kill -KILL "$NGINX_PID"; exit 0; }
	sleep 0.01
done ) &
watcher=$!
build_ok --cache "$TMP/m12-cache" --remote-cache "$URL" --remote-upload --remote-timeout 60 world.wad.json
wait "$watcher" || true
kill -0 "$NGINX_PID" 2> /dev/null && fail "nginx was not killed during the build"
wait "$NGINX_PID" 2> /dev/null || true
NGINX_PID=
check_rebaked w/a w/b w/c
want_warnings 1
want_remote down true
want_remote uploaded 1
tail -n +$((n0 + 1)) "$SRV/access.log" > "$TMP/log12"
[ "$(grep -c "^PUT /ac/" "$TMP/log12")" = 1 ] || fail "expected one entry uploaded: $(cat "$TMP/log12")"
grep -q "^GET /ac/$second_key" "$TMP/log12" && fail "the held lookup was answered"
check_exist "$STORE/ac/$(key_of "$first_vol")"
cmp_tree "$TMP/ref" out

# ---- a server that drops the connection mid-body: nothing uploaded over what it holds ----
cat > "$SRV/dropper.py" <<'PY'
# GET /ac/: the record; GET /cas/: the full Content-Length, half the body, then the
# connection closes. HEAD and PUT are logged (and PUT refused: nothing may be stored here).
import http.server, os, sys
store, log = sys.argv[1], open(sys.argv[2], "a", buffering=1)
class H(http.server.BaseHTTPRequestHandler):
    protocol_version = "HTTP/1.1"
    def log_message(self, *a): pass
    def body(self):
        p = os.path.join(store, self.path.lstrip("/"))
        return open(p, "rb").read() if os.path.isfile(p) else None
    def do_GET(self):
        log.write("GET %s\n" % self.path)
        b = self.body()
        if b is None:
            self.send_response(404); self.send_header("Content-Length", "0"); self.end_headers(); return
        self.send_response(200); self.send_header("Content-Length", str(len(b))); self.end_headers()
        if "/cas/" in self.path:
            self.wfile.write(b[: len(b) // 2]); self.wfile.flush(); self.close_connection = True
        else:
            self.wfile.write(b)
    def do_HEAD(self):
        log.write("HEAD %s\n" % self.path)
        self.send_response(200 if self.body() is not None else 404)
        self.send_header("Content-Length", "0"); self.end_headers()
    def do_PUT(self):
        log.write("PUT %s\n" % self.path)
        self.send_response(500); self.send_header("Content-Length", "0"); self.end_headers()
s = http.server.ThreadingHTTPServer(("127.0.0.1", int(sys.argv[3])), H)
open(sys.argv[4], "w").write("up\n")
s.serve_forever()
PY
cp -a "$TMP/farm/out/.kiln/cache/." "$STORE/" # the first farm's entries (rays 16)
DPORT=$(free_port)
python3 "$SRV/dropper.py" "$STORE" "$SRV/dropper.log" "$DPORT" "$SRV/dropper.up" &
dropper=$!
for i in $(seq 100); do [ -e "$SRV/dropper.up" ] && break; sleep 0.05; done
[ -e "$SRV/dropper.up" ] || fail "the dropping server did not start"
machine "$TMP/m13"
cd "$TMP/m13"
build_ok --remote-cache "http://127.0.0.1:$DPORT" --remote-upload world.wad.json
kill "$dropper" 2> /dev/null || true
wait "$dropper" 2> /dev/null || true
check_rebaked w/a w/b w/c
want_warnings 1
grep -q "transfer closed with .* bytes remaining" "$TMP/stderr" || fail "mid-body: $(cat "$TMP/stderr")"
grep -q "^PUT" "$SRV/dropper.log" && fail "uploaded over an entry the server holds: $(grep ^PUT "$SRV/dropper.log")"
cmp_tree "$TMP/ref" out
cd "$TMP"
echo ok
