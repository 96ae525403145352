// Stage `bin` (CPU twin: src/cpu/bin.rs): layer l = min(⌊x/Δx⌋, M − 1),
// count, exclusive scan, stable scatter, so that layer l of trajectory t holds
// dst[t N + offsets[t(M+1) + l] ..]. One workgroup of 256 per trajectory; the
// scatter walks the particles in chunks of 256 in their previous order: the
// invocations load a chunk and compute its layers, invocation 0 hands out the
// destinations in order (one cursor increment per particle), and all of them
// move the particles. That keeps the sort stable (the CPU order).
// Uses shared/params.wgsl.

@group(0) @binding(0) var<uniform> run: RunParams;
@group(0) @binding(2) var<storage, read> src: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read_write> dst: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read_write> offsets: array<u32>;
// Layer of each particle in the current order (old on entry, new on exit).
@group(0) @binding(5) var<storage, read_write> layers: array<u32>;
// Per trajectory: particles that moved by more than one layer (accumulated).
@group(0) @binding(6) var<storage, read_write> jumps: array<atomic<u32>>;

const WG: u32 = 256u;
// Largest M this kernel handles (workgroup memory); checked on the host.
const MAX_LAYERS: u32 = 2048u;

var<workgroup> cursor: array<atomic<u32>, MAX_LAYERS>;
var<workgroup> chunk_layer: array<u32, WG>;
var<workgroup> chunk_dst: array<u32, WG>;
var<workgroup> partial: array<u32, WG>;

fn layer_of(x: f32) -> u32 {
    return min(u32(x * run.inv_dx), run.m - 1u);
}

@compute @workgroup_size(256)
fn bin(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_id) lid3: vec3<u32>) {
    let t = wid.x;
    let lid = lid3.x;
    let n = run.n;
    let m = run.m;
    let base = t * n;
    let obase = t * (m + 1u);

    // Count.
    for (var l = lid; l < m; l = l + WG) {
        atomicStore(&cursor[l], 0u);
    }
    workgroupBarrier();
    var my_jumps = 0u;
    for (var i = lid; i < n; i = i + WG) {
        let l = layer_of(src[base + i].x);
        let old = layers[base + i];
        let d = select(old - l, l - old, l >= old);
        if (d > 1u && m - d > 1u) {
            my_jumps = my_jumps + 1u;
        }
        atomicAdd(&cursor[l], 1u);
    }
    if (my_jumps > 0u) {
        atomicAdd(&jumps[t], my_jumps);
    }
    workgroupBarrier();
    storageBarrier();

    // Exclusive scan: each invocation sums a contiguous segment of layers.
    let seg = (m + WG - 1u) / WG;
    let l0 = min(lid * seg, m);
    let l1 = min(l0 + seg, m);
    var s = 0u;
    for (var l = l0; l < l1; l = l + 1u) {
        s = s + atomicLoad(&cursor[l]);
    }
    partial[lid] = s;
    workgroupBarrier();
    if (lid == 0u) {
        var acc = 0u;
        for (var k = 0u; k < WG; k = k + 1u) {
            let v = partial[k];
            partial[k] = acc;
            acc = acc + v;
        }
        offsets[obase + m] = acc;
    }
    workgroupBarrier();
    var run_sum = partial[lid];
    for (var l = l0; l < l1; l = l + 1u) {
        let c = atomicLoad(&cursor[l]);
        offsets[obase + l] = run_sum;
        atomicStore(&cursor[l], run_sum);
        run_sum = run_sum + c;
    }
    workgroupBarrier();

    // Stable scatter, one chunk of WG particles at a time.
    let chunks = (n + WG - 1u) / WG;
    for (var c = 0u; c < chunks; c = c + 1u) {
        let i = c * WG + lid;
        let valid = i < n;
        var p = vec4<f32>(0.0);
        var l = 0xffffffffu;
        if (valid) {
            p = src[base + i];
            l = layer_of(p.x);
        }
        chunk_layer[lid] = l;
        workgroupBarrier();
        if (lid == 0u) {
            let count = min(WG, n - c * WG);
            for (var k = 0u; k < count; k = k + 1u) {
                let lk = chunk_layer[k];
                let j = atomicLoad(&cursor[lk]);
                chunk_dst[k] = j;
                atomicStore(&cursor[lk], j + 1u);
            }
        }
        workgroupBarrier();
        if (valid) {
            let j = chunk_dst[lid];
            dst[base + j] = p;
            layers[base + j] = l;
        }
        workgroupBarrier();
    }
}
