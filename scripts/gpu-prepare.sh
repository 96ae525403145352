#!/usr/bin/env bash
# Prepares the kit that scripts/gpu-check.sh runs from on a GPU machine that has
# no Rust toolchain and no network (the project's lent device machines): the
# release binary, the GPU test binary and the Vulkan loader's package, in
# .gpu-kit/ (ignored by git; about 25 MB). Run it here, then carry .gpu-kit.
# Usage: bash scripts/gpu-prepare.sh
set -euo pipefail
cd "$(dirname "$0")/.."
kit=.gpu-kit
rm -rf "$kit"
mkdir -p "$kit/gl"
cargo build --release 2>&1 | tail -1
cp target/release/granwgpu "$kit/granwgpu"
# The path of the integration-test binary of tests/gpu.rs, from cargo's messages.
test_bin=$(cargo test --release --test gpu --no-run --message-format=json 2>/dev/null |
    jq -r 'select(.reason == "compiler-artifact" and .target.name == "gpu" and .executable != null) | .executable' |
    tail -1)
[ -x "$test_bin" ] || { echo "gpu-prepare: no test binary for tests/gpu.rs" >&2; exit 1; }
cp "$test_bin" "$kit/gpu-tests"
# The Vulkan loader (libvulkan.so.1) for amd64, and libGLdispatch (libglvnd0),
# which the NVIDIA driver's Vulkan library needs; the driver brings its ICD.
lists=/tmp/gpu-kit-apt
mkdir -p "$lists/partial"
o=(-oAPT::Architecture=amd64 -oAPT::Architectures=amd64 -oDir::State::Lists="$lists")
apt-get "${o[@]}" update >/dev/null
(cd "$kit/gl" && apt-get "${o[@]}" download libvulkan1 libglvnd0 >/dev/null)
git describe --always --dirty >"$kit/commit"
du -sh "$kit"
ls -l "$kit" "$kit/gl"
