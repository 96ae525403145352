// Stage `bin` (CPU twin: src/cpu/bin.rs): layer l = min(⌊x/Δx⌋, M − 1),
// count, exclusive scan, stable scatter, so that layer l of trajectory t holds
// dst[t N + offsets[t(M+1) + l] ..]. One workgroup of 256 per trajectory; the
// scatter walks the particles in chunks of 256 in their previous order and
// gives particle i of a chunk the destination
//   cursor[l_i] + #{k < i in the chunk : l_k = l_i},
// then advances each cursor by its layer's count in the chunk. That keeps the
// sort stable (the CPU order). How the ranks are found is the pipeline
// constant SCATTER (`granwgpu::gpu::BinScatter`; every variant gives the same
// destinations, and tests/gpu.rs holds each to the CPU order):
//   0 `serial`: invocation 0 walks the chunk, one load and store of the
//     layer's cursor in workgroup memory per particle;
//   1 `run`: the same walk, with the cursor of a run of equal layers (the
//     common case: the particles arrive sorted by their old layer) kept in a
//     register, so most steps wait on no workgroup-memory round trip;
//   2 `sorted`: all invocations sort the chunk's keys (layer, index) with a
//     bitonic network (36 barrier-separated rounds), then each finds its rank
//     as its sorted position minus the first position of its layer (a binary
//     search), and the last of each layer advances the cursor.
// Uses shared/params.wgsl.

@group(0) @binding(0) var<uniform> run: RunParams;
@group(0) @binding(2) var<storage, read> src: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read_write> dst: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read_write> offsets: array<u32>;
// Layer of each particle in the current order (old on entry, new on exit).
@group(0) @binding(5) var<storage, read_write> cell_index: array<u32>;
// Per trajectory: particles that moved by more than one layer (accumulated).
@group(0) @binding(6) var<storage, read_write> jumps: array<atomic<u32>>;
// Rough spheres' spins, scattered with their particles (unused when smooth).
@group(0) @binding(7) var<storage, read> spin_src: array<vec4<f32>>;
@group(0) @binding(8) var<storage, read_write> spin_dst: array<vec4<f32>>;

const WG: u32 = 256u;
// MAX_CELLS, the largest M this kernel handles (workgroup memory), is
// generated from `granwgpu::gpu::MAX_CELLS` and checked on the host.
// The sorted variant's keys are (l << 8) | i for particle i of a chunk
// (WG = 256: eight bits of index); an empty slot's key sorts after them all.
const NO_KEY: u32 = 0xffffffffu;
override SCATTER: u32 = 0u;

var<workgroup> cursor: array<atomic<u32>, MAX_CELLS>;
var<workgroup> chunk_layer: array<u32, WG>;
var<workgroup> chunk_dst: array<u32, WG>;
var<workgroup> partial: array<u32, WG>;

fn layer_of(x: f32) -> u32 {
    return min(u32(x * run.inv_dx), run.m - 1u);
}

// SCATTER 0 and 1, run by invocation 0 over the `count` particles of a chunk.
fn rank_serial(count: u32) {
    if (SCATTER == 0u) {
        for (var k = 0u; k < count; k = k + 1u) {
            let lk = chunk_layer[k];
            let j = atomicLoad(&cursor[lk]);
            chunk_dst[k] = j;
            atomicStore(&cursor[lk], j + 1u);
        }
        return;
    }
    var run_l = chunk_layer[0];
    var j = atomicLoad(&cursor[run_l]);
    for (var k = 0u; k < count; k = k + 1u) {
        let lk = chunk_layer[k];
        if (lk != run_l) {
            atomicStore(&cursor[run_l], j);
            run_l = lk;
            j = atomicLoad(&cursor[lk]);
        }
        chunk_dst[k] = j;
        j = j + 1u;
    }
    atomicStore(&cursor[run_l], j);
}

// SCATTER 2, run by every invocation; ends with chunk_dst complete and the
// cursors advanced (both behind a barrier).
fn rank_sorted(lid: u32, valid: bool, l: u32) {
    chunk_layer[lid] = select(NO_KEY, (l << 8u) | lid, valid);
    workgroupBarrier();
    for (var k = 2u; k <= WG; k = k << 1u) {
        for (var h = k >> 1u; h > 0u; h = h >> 1u) {
            let other = lid ^ h;
            if (other > lid) {
                let a = chunk_layer[lid];
                let b = chunk_layer[other];
                if ((a > b) == ((lid & k) == 0u)) {
                    chunk_layer[lid] = b;
                    chunk_layer[other] = a;
                }
            }
            workgroupBarrier();
        }
    }
    let key = chunk_layer[lid];
    var last = false;
    var next = 0u;
    if (key != NO_KEY) {
        let lk = key >> 8u;
        // First sorted position of layer lk: the least p with key[p] ≥ lk·256.
        var lo = 0u;
        var hi = lid;
        while (lo < hi) {
            let mid = (lo + hi) >> 1u;
            if (chunk_layer[mid] < (lk << 8u)) {
                lo = mid + 1u;
            } else {
                hi = mid;
            }
        }
        let j = atomicLoad(&cursor[lk]) + lid - lo;
        chunk_dst[key & 0xffu] = j;
        // NO_KEY >> 8 is no layer, so the last key of a layer is seen here.
        last = lid + 1u == WG || (chunk_layer[lid + 1u] >> 8u) != lk;
        next = j + 1u;
    }
    workgroupBarrier();
    if (last) {
        atomicStore(&cursor[key >> 8u], next);
    }
    workgroupBarrier();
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
        let old = cell_index[base + i];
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
        if (SCATTER == 2u) {
            rank_sorted(lid, valid, l);
        } else {
            chunk_layer[lid] = l;
            workgroupBarrier();
            if (lid == 0u) {
                rank_serial(min(WG, n - c * WG));
            }
            workgroupBarrier();
        }
        if (valid) {
            let j = chunk_dst[lid];
            dst[base + j] = p;
            cell_index[base + j] = l;
            if (run.eta_t > 0.0) {
                spin_dst[base + j] = spin_src[base + i];
            }
        }
        workgroupBarrier();
    }
}
