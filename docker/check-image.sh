#!/usr/bin/env bash
# Build docker/Dockerfile with podman (no Docker engine runs on these machines), start the image's
# entrypoint from its file system with chroot, and check /healthz and a replay of the sample.
# This checks the image's CONTENTS and ENTRYPOINT, not container isolation (namespaces, cgroups,
# the network and user mapping of a real `docker run`). See ../shared/docs/container-build.md.
#   bash docker/check-image.sh [--build-only]     (--build-only: build the image, check nothing;
#   .ci/run builds it so while the tests run, then calls this again: the build is then cached)
set -euo pipefail
cd "$(dirname "$0")/.."
build_only=false
case "${1:-}" in --build-only) build_only=true ;; "") ;; *) echo "usage: $0 [--build-only]" >&2; exit 2 ;; esac
log() { echo "[check-image] $*"; }

if ! command -v podman >/dev/null || ! command -v debootstrap >/dev/null; then
  log "installing podman and debootstrap"
  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq podman debootstrap >/dev/null
fi
if ! podman image exists localhost/bidil-base:bookworm; then
  log "building a Debian bookworm base (python3 3.11, as python:3.11-slim)"
  rootfs=$(mktemp -d)
  mirror=$(awk '/^URIs:/{print $2; exit}' /etc/apt/sources.list.d/debian.sources)
  debootstrap --variant=minbase --include=python3,python3-venv,python3-pip,ca-certificates bookworm "$rootfs" "$mirror" >/dev/null
  tar -C "$rootfs" -c . | podman import - localhost/bidil-base:bookworm >/dev/null
  rm -rf "$rootfs"
fi
cert=$(pip config list 2>/dev/null | sed -n "s/^global.cert='\(.*\)'/\1/p" | head -1)
wheels=$(pip config list 2>/dev/null | sed -n "s/^global.find-links='\(.*\)'/\1/p" | head -1)
cert=${cert:-/etc/ssl/certs/ca-certificates.crt}
vols=(--volume "$cert:/etc/ssl/certs/ca-certificates.crt:ro")
extra=""
if [ -n "$wheels" ] && [ -d "$wheels" ]; then vols+=(--volume "$wheels:/wheels:ro"); extra="--find-links /wheels"; fi
log "podman build docker/Dockerfile"
podman build --isolation chroot --network host "${vols[@]}" \
  --build-arg BASE=localhost/bidil-base:bookworm --build-arg PIP_EXTRA="$extra" --build-arg TORCH_INDEX= \
  -f docker/Dockerfile -t bidil-drive:test . >/tmp/bidil-image-build.log 2>&1 || { tail -40 /tmp/bidil-image-build.log; exit 1; }
if $build_only; then log "built bidil-drive:test"; exit 0; fi

user=$(podman image inspect bidil-drive:test --format '{{.Config.User}}')
entry=$(podman image inspect bidil-drive:test --format '{{join .Config.Entrypoint " "}}')
health=$(podman image inspect bidil-drive:test --format '{{.Config.Healthcheck}}' 2>/dev/null || true)
log "image user: $user; entrypoint: $entry"
[ "$user" = "bidil" ] || { log "the image must run as the non-root user bidil"; exit 1; }
case "$entry" in "bidil-drive --host 0.0.0.0") ;; *) log "unexpected entrypoint"; exit 1 ;; esac
mnt=$(podman image mount bidil-drive:test)
port=$(python3 -c "import socket; s=socket.socket(); s.bind(('127.0.0.1', 0)); print(s.getsockname()[1])")
# the entrypoint, as the image has it, on loopback (chroot shares the host network)
chroot --userspec=10001:10001 "$mnt" /usr/bin/env PATH=/opt/bidil/bin:/usr/bin:/bin HOME=/home/bidil \
  $entry --port "$port" >/tmp/bidil-image-run.log 2>&1 &
pid=$!
report=$(mktemp -d)
cleanup() { kill "$pid" 2>/dev/null || true; wait "$pid" 2>/dev/null || true; podman image unmount bidil-drive:test >/dev/null || true
            rm -rf "$report"; }
trap cleanup EXIT
for _ in $(seq 1 60); do
  if curl -fsS "http://127.0.0.1:$port/healthz" >/tmp/bidil-healthz.json 2>/dev/null; then break; fi
  sleep 0.5
done
log "healthz: $(cat /tmp/bidil-healthz.json 2>/dev/null || echo 'no answer')"
grep -q '"status":"ok"' /tmp/bidil-healthz.json || { tail -20 /tmp/bidil-image-run.log; exit 1; }
# the HEALTHCHECK command itself, run inside the image's file system
chroot --userspec=10001:10001 "$mnt" /opt/bidil/bin/python3 -c \
  "import urllib.request; assert urllib.request.urlopen('http://127.0.0.1:$port/healthz', timeout=4).status == 200"
log "replaying the sample through the image's server"
.venv/bin/bidil-replay recordings/sample --url "ws://127.0.0.1:$port" --report "$report/replay" | tail -1
grep -q "listening on 0.0.0.0" /tmp/bidil-image-run.log && log "the server warned about the 0.0.0.0 bind, as it should"
log "ok: the image builds, serves /healthz and drives a replay (image contents and entrypoint checked, not container isolation)"
