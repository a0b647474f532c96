#!/usr/bin/env bash
# Installs every Debian 12 package kiln needs to build, test and bake. Idempotent: a package
# already present is skipped, so a second run costs one dpkg query per package.
set -euo pipefail
pkgs=(
  build-essential cmake pkg-config ninja-build
  python3                                        # the include-rule check (build), fixtures (tests)
  python3-jsonschema                             # tests: --json events against their schema
  libjansson-dev libjsmn-dev                     # JSON: syntax errors with line:col, token offsets
  libtinygltf-dev nlohmann-json3-dev libstb-dev  # glTF 2.0 / GLB (tinygltf needs json + stb)
  libdraco-dev                                   # KHR_draco_mesh_compression
  libopenexr-dev                                 # sky EXR input and EXR debug slices (C API)
  libssl-dev                                     # SHA-256 (libcrypto) for keys and the cache
  libcurl4-openssl-dev                           # the shared cache over HTTP (docs/farm.md)
  nginx-light                                    # tests: the shared cache's real server (WebDAV)
  slurm-wlm munge                                # tests: the nightly on a one-node Slurm (t0025), daemons
                                                 # started by the test only: in a container invoke-rc.d
                                                 # starts none (no runlevel, or policy-rc.d), and slurmd's
                                                 # and slurmctld's init scripts need /etc/slurm/slurm.conf
  libpng-dev                                     # PNG debug images
  libvulkan-dev mesa-vulkan-drivers glslang-tools vulkan-validationlayers  # Vulkan baker
  libembree-dev                                  # the independent path tracer (tests, bench)
  chromium                                       # tests: the --report page opened in headless Chromium
)
missing=()
for p in "${pkgs[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q 'install ok installed' || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "install-deps: installing ${missing[*]}" >&2
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -q
  apt-get install -y -q --no-install-recommends "${missing[@]}"
fi
