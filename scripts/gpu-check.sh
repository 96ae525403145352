#!/usr/bin/env bash
# The prepared device check (issues 3, 7 and 16): the GPU parity tests on the
# real adapter, then throughput of the paper's scene at several trajectory
# counts, of each kernel variant, of the other workloads (rough spheres and
# the white-noise thermostat among them), and of the CPU, with the
# per-stage split, effective bandwidth and busy share.
#
# The lent device machines have no Rust toolchain and no network, so the
# binaries come from a kit built here by scripts/gpu-prepare.sh (.gpu-kit/,
# carried with the call); without a kit the script builds with cargo.
#
#   bash scripts/gpu-prepare.sh                       # here, once per commit
#   bash scripts/gpu-check.sh                         # there (carry .gpu-kit)
#   BACKEND=vulkan TRAJECTORIES="2 8" VARIANT_TRAJECTORIES=8 bash scripts/gpu-check.sh
#                                                     # dry run on lavapipe
#
# Writes $OUT (or ./gpu-check)/log.txt and bench.json (two files: the device
# tool returns at most eight). Runs on to the end when one step fails, and
# exits non-zero if any did.
set -uo pipefail
cd "$(dirname "$0")/.."
out="${OUT:-gpu-check}"
mkdir -p "$out"
log="$out/log.txt"
: >"$log"
backend="${BACKEND:-auto}"
trajectories="${TRAJECTORIES:-100 1000 4000}"
steps="${STEPS:-100}"
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-/tmp}"
failed=0
say() { echo "== $*" | tee -a "$log"; }
step() { # step NAME CMD...: run, log, remember a failure
    local name=$1
    shift
    say "$name: $*"
    "$@" 2>&1 | tee -a "$log"
    local rc=${PIPESTATUS[0]}
    if [ "$rc" -ne 0 ]; then
        say "$name FAILED (exit $rc)"
        failed=1
    fi
}

kit=.gpu-kit
if [ -x "$kit/granwgpu" ]; then
    bin="$kit/granwgpu"
    tests=("$kit/gpu-tests")
    built=$(cat "$kit/commit" 2>/dev/null || echo '?')
    here=$(git describe --always --dirty 2>/dev/null || echo '?')
    say "kit built at $built; this tree is $here"
    [ "$built" = "$here" ] || [ "$here" = "?" ] || say "WARNING: the kit is not of this tree: rerun scripts/gpu-prepare.sh"
else
    if ! command -v cargo >/dev/null; then
        say "no $kit and no cargo here: run scripts/gpu-prepare.sh where Rust is installed, and carry $kit"
        exit 2
    fi
    step build cargo build --release
    bin=target/release/granwgpu
    tests=(cargo test --release --test gpu --)
fi

# The Vulkan loader, when the machine lacks one; the NVIDIA ICD, when the
# loader does not find it by itself.
if ! ldconfig -p | grep 'libvulkan\.so\.1' >/dev/null; then
    for f in "$kit"/gl/*.deb; do
        [ -f "$f" ] && dpkg -x "$f" /
    done
    ldconfig
fi
nv_icd=/usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json
if [ -z "${VK_DRIVER_FILES:-}" ] && [ -f "$nv_icd" ] &&
    ! ls /usr/share/vulkan/icd.d /etc/vulkan/icd.d 2>/dev/null | grep -i nvidia >/dev/null; then
    export VK_DRIVER_FILES="$nv_icd"
fi
command -v nvidia-smi >/dev/null &&
    step gpu nvidia-smi --query-gpu=name,driver_version,clocks.sm,clocks.max.sm,clocks.mem,memory.total --format=csv
step devices "$bin" devices

# Parity with the CPU twins on the adapter that `auto` picks (hardware first).
GRANWGPU_REQUIRE_GPU=1 step tests "${tests[@]}"

# Throughput: the paper's scene (alpha = 0.9, L_x = 0.9 L_c, 100 per layer) at
# several trajectory counts (occupancy), then the other workloads, then the CPU.
json="$out/bench.json" # a JSON array of the arrays that each bench call writes
tmp=$(mktemp -d)
n=0
bench() { # bench ARGS...: the human summary to the log, the JSON to $tmp
    n=$((n + 1))
    step bench "$bin" bench "$@" --json-out "$tmp/$n.json"
}
for t in $trajectories; do
    bench --backend "$backend" --workload paper1000 --trajectories "$t" --steps "$steps" --repeats 5
done
# Kernel variants (src/gpu/tuning.rs) at 1000 trajectories; the default
# (serial, zero-filled) runs again first, for the spread of one version.
for v in serial run sorted; do
    for z in 1 0; do
        GRANWGPU_BIN_SCATTER=$v GRANWGPU_ZERO_WORKGROUP_MEMORY=$z \
            bench --backend "$backend" --workload paper1000 --trajectories "${VARIANT_TRAJECTORIES:-1000}" \
            --steps "$steps" --repeats 5
    done
done
bench --backend "$backend" --workload column --workload homogeneous --steps $((5 * steps)) --repeats 5
# The effects (issue 16) against the smooth homogeneous workload, 64 trajectories.
bench --backend "$backend" --workload homogeneous --workload rough --workload white-noise --trajectories 64 \
    --steps "$steps" --repeats 3
# A box (issue 23): SPARTA's deck, one trajectory of 10^6 particles in 10^4
# cells (bin in parts, cursors in global memory), and 16 of them; the CPU
# engine on the same machine's cores beside it.
bench --backend "$backend" --workload box3d --steps 20 --repeats 3
bench --backend "$backend" --workload box3d --trajectories 16 --steps 10 --repeats 3
bench --backend cpu --workload box3d --steps 10 --repeats 3
bench --backend cpu --workload paper1000 --repeats 3
{
    echo "["
    sep=""
    for f in "$tmp"/*.json; do
        [ -f "$f" ] || continue
        printf '%s' "$sep"
        cat "$f"
        sep=","
    done
    echo "]"
} >"$json"
rm -rf "$tmp"
# The short table last (the device tool returns the end of the output).
say "summary"
grep -E "^[a-z0-9-]+ +.*particle-steps/s|^    (bin|collide) |effective bandwidth|stages busy" "$log" | grep -v '^==' || true
say "done (failed: $failed)"
exit "$failed"
