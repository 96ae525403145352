// Stage `bin` (CPU twin: src/cpu/bin.rs): layer l = min(⌊x/Δx⌋, M − 1)
// (in a box the cell i + n_x (j + n_y k) of the three clamped ⌊x_a/Δx_a⌋),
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
//     search), and the last of each layer advances the cursor;
//   3 `scan`: all invocations take an inclusive prefix sum (Hillis–Steele,
//     8 rounds of two barriers) of one-hot class words: with c the cell's
//     offset from the chunk's least cell (c < SCAN_CLASSES = 12), word c / 3
//     of a vec4 holds 1 << 10 (c mod 3) (three 10-bit counts per word; a
//     chunk adds at most 256 to each), so the exclusive sum's field c is the
//     rank; lane c then advances cursor c by the chunk's total. A chunk
//     spanning more cells (a box's, or long moves) takes the `run` walk.
// A trajectory of at most BIN_CHUNKS chunks in at most MAX_CELLS cells is
// binned in one dispatch (part BIN_ALL), its counts and cursors in
// workgroup memory. A larger one (the pipeline constant GLOBAL_CURSORS)
// keeps them in global memory, one run of M per trajectory in `gcursor`,
// and is binned in several dispatches, each a `BinPart` of the host's
// (`gpu::resources::bin_parts`): counts of BIN_CHUNKS chunks each
// (BIN_COUNT), the scan (BIN_SCAN), scatters of BIN_CHUNKS chunks each in
// order (BIN_SCATTER). The same counting sort, the same result; no
// invocation loops more than ~2¹⁵ times per dispatch (lavapipe ends every
// invocation's loops after 65 535 iterations in all).
// BIN_COUNTED in the step's flags: the last step's collide applied this
// step's flight and counted the cells (its STREAM_NEXT): no count here,
// only the scan of those counts and the scatter.
// Uses shared/params.wgsl, shared/flight.wgsl, shared/layer.wgsl and
// shared/offsets.wgsl.

@group(0) @binding(0) var<uniform> run: RunParams;
// The step's parameters: with STREAM_FUSED in its flags, bin applies the
// step's flight to each particle as it reads it (no stream pass ran).
@group(0) @binding(1) var<uniform> stp: StepParams;
@group(0) @binding(2) var<storage, read> src: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read_write> dst: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read_write> offsets: array<u32>;
// Cell of each particle in the current order (old on entry, new on exit),
// unless OLD_FROM_OFFSETS (a stand-in then).
@group(0) @binding(5) var<storage, read_write> cell_index: array<u32>;
// Per trajectory: particles that moved by more than one layer (accumulated).
@group(0) @binding(6) var<storage, read_write> jumps: array<atomic<u32>>;
// Rough spheres' spins, scattered with their particles (unused when smooth).
@group(0) @binding(7) var<storage, read> spin_src: array<vec4<f32>>;
@group(0) @binding(8) var<storage, read_write> spin_dst: array<vec4<f32>>;
// A box's (y, z), scattered with their particles (stand-ins otherwise).
@group(0) @binding(9) var<storage, read> yz_src: array<vec2<f32>>;
@group(0) @binding(10) var<storage, read_write> yz_dst: array<vec2<f32>>;
// The cursors of every trajectory when GLOBAL_CURSORS, and the counts a
// collide with STREAM_NEXT made for this bin (BIN_COUNTED in its flags; a
// stand-in where neither is used).
@group(0) @binding(11) var<storage, read_write> gcursor: array<atomic<u32>>;
// This dispatch's part of the stage (one slot per dispatch).
@group(0) @binding(12) var<uniform> part: BinPart;
// A mixture's species indices (MIXED), scattered with their particles.
@group(0) @binding(13) var<storage, read> kind_src: array<u32>;
@group(0) @binding(14) var<storage, read_write> kind_dst: array<u32>;
override MIXED: bool = false;

const WG: u32 = 256u;
// MAX_CELLS, the largest M this kernel handles (workgroup memory), is
// generated from `granwgpu::gpu::MAX_CELLS` and checked on the host.
// The sorted variant's keys are (l << 8) | i for particle i of a chunk
// (WG = 256: eight bits of index); an empty slot's key sorts after them all.
const NO_KEY: u32 = 0xffffffffu;
override SCATTER: u32 = 0u;
override GLOBAL_CURSORS: bool = false;

var<workgroup> cursor: array<atomic<u32>, MAX_CELLS>;
// This trajectory's first cursor in gcursor (t M).
var<private> cbase: u32;

fn cursor_load(l: u32) -> u32 {
    if (GLOBAL_CURSORS) {
        return atomicLoad(&gcursor[cbase + l]);
    }
    return atomicLoad(&cursor[l]);
}

fn cursor_store(l: u32, v: u32) {
    if (GLOBAL_CURSORS) {
        atomicStore(&gcursor[cbase + l], v);
    } else {
        atomicStore(&cursor[l], v);
    }
}

fn cursor_add(l: u32, v: u32) {
    if (GLOBAL_CURSORS) {
        atomicAdd(&gcursor[cbase + l], v);
    } else {
        atomicAdd(&cursor[l], v);
    }
}

// A workgroup barrier that also orders the global cursors' accesses.
fn cursor_barrier() {
    workgroupBarrier();
    if (GLOBAL_CURSORS) {
        storageBarrier();
    }
}
var<workgroup> chunk_layer: array<u32, WG>;
var<workgroup> chunk_dst: array<u32, WG>;
var<workgroup> partial: array<u32, WG>;
// The scan variant's class words (one buffer: 4 KiB, which keeps the kernel
// within WebGPU's default 16 KiB of workgroup memory), its chunk's least and
// greatest cell, and the least one for all (NO_KEY: the chunk spans too many).
const SCAN_CLASSES: u32 = 12u;
var<workgroup> class_sum: array<vec4<u32>, WG>;
var<workgroup> chunk_lo: atomic<u32>;
var<workgroup> chunk_hi: atomic<u32>;
var<workgroup> chunk_base: u32;

// Particle k of src as this step's bin sees it: flown (shared/flight.wgsl)
// when the stream is fused into bin, as read otherwise. The count and the
// scatter each compute it, with the same arithmetic, so they agree.
fn particle(k: u32) -> vec4<f32> {
    let p = src[k];
    if ((stp.flags & STREAM_FUSED) != 0u) {
        return flown(p);
    }
    return p;
}

// A box's cell coordinates (i, j, k) of a position (x, y, z): `BoxGrid::cell_of`.
fn box_coordinates(x: f32, q: vec2<f32>) -> vec3<u32> {
    return vec3<u32>(
        min(u32(x * run.inv_dx), run.nx - 1u),
        min(u32(q.x * run.inv_dy), run.ny - 1u),
        min(u32(q.y * run.inv_dz), run.nz - 1u),
    );
}

fn box_index(c: vec3<u32>) -> u32 {
    return c.x + run.nx * (c.y + run.ny * c.z);
}

// Whether a coordinate moved by more than one cell (periodic distance) on
// an axis of n cells.
fn far(a: u32, b: u32, n: u32) -> bool {
    let d = select(b - a, a - b, a >= b);
    return d > 1u && n - d > 1u;
}

// A box with Lees–Edwards boundaries (a sheared box).
override LEES_EDWARDS: bool = false;

// OLD_FROM_OFFSETS (the host's variant GRANWGPU_BIN_OLD_CELL=offsets): a
// particle's old cell, for the count of multi-cell moves, is found from the
// last bin's offsets, which the count reads before the scan overwrites them
// (the particles are stored in that order, so it is the cell the last bin
// gave them), and no per-particle cell index is stored: 8 bytes a
// particle-step less, for a few cached loads of the offsets.
override OLD_FROM_OFFSETS: bool = false;

// The cell that held particle i of trajectory t (an index into its run of
// src) after the last bin, from a cell `start` with offsets[start] ≤ i (the
// cell of an earlier particle): up to 8 cells forward, else by bisection
// (shared/offsets.wgsl); the count's
// invocations each walk their own particles in order, a chunk apart, so a
// step of 256 particles crosses a few cells.
fn old_cell_after(t: u32, i: u32, start: u32) -> u32 {
    let o = t * (run.m + 1u);
    var c = start;
    for (var k = 0u; k < 8u; k = k + 1u) {
        if (c + 1u >= run.m || offsets[o + c + 1u] > i) {
            return c;
        }
        c = c + 1u;
    }
    return cell_of_particle(t, i);
}

// The cell of particle `i` (index into src) and whether it jumped from its
// old cell `old` by more than one cell along some axis.
fn cell_and_jump(p: vec4<f32>, i: u32, old: u32) -> vec2<u32> {
    if (run.dims == 3u) {
        let c = box_coordinates(p.x, yz_src[i]);
        let nxy = run.nx * run.ny;
        let o = vec3<u32>(old % run.nx, (old / run.nx) % run.ny, old / nxy);
        // With Lees–Edwards boundaries x moves with the flow and jumps by δ
        // at a y crossing: y and z alone count (`cpu::bin_box`).
        let jump = (!LEES_EDWARDS && far(c.x, o.x, run.nx)) || far(c.y, o.y, run.ny) || far(c.z, o.z, run.nz);
        return vec2<u32>(box_index(c), select(0u, 1u, jump));
    }
    let l = layer_of(p.x);
    let d = select(old - l, l - old, l >= old);
    return vec2<u32>(l, select(0u, 1u, d > 1u && run.m - d > 1u));
}

// SCATTER 0 and 1, run by invocation 0 over the `count` particles of a chunk.
fn rank_serial(count: u32) {
    if (SCATTER == 0u) {
        for (var k = 0u; k < count; k = k + 1u) {
            let lk = chunk_layer[k];
            let j = cursor_load(lk);
            chunk_dst[k] = j;
            cursor_store(lk, j + 1u);
        }
        return;
    }
    var run_l = chunk_layer[0];
    var j = cursor_load(run_l);
    for (var k = 0u; k < count; k = k + 1u) {
        let lk = chunk_layer[k];
        if (lk != run_l) {
            cursor_store(run_l, j);
            run_l = lk;
            j = cursor_load(lk);
        }
        chunk_dst[k] = j;
        j = j + 1u;
    }
    cursor_store(run_l, j);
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
        let j = cursor_load(lk) + lid - lo;
        chunk_dst[key & 0xffu] = j;
        // NO_KEY >> 8 is no layer, so the last key of a layer is seen here.
        last = lid + 1u == WG || (chunk_layer[lid + 1u] >> 8u) != lk;
        next = j + 1u;
    }
    cursor_barrier();
    if (last) {
        cursor_store(key >> 8u, next);
    }
    cursor_barrier();
}

// SCATTER 3, run by every invocation (`count` particles in the chunk);
// ends with chunk_dst complete and the cursors advanced (behind a barrier).
fn rank_scan(lid: u32, valid: bool, l: u32, count: u32) {
    if (lid == 0u) {
        atomicStore(&chunk_lo, NO_KEY);
        atomicStore(&chunk_hi, 0u);
    }
    workgroupBarrier();
    if (valid) {
        atomicMin(&chunk_lo, l);
        atomicMax(&chunk_hi, l);
    }
    workgroupBarrier();
    if (lid == 0u) {
        let lo = atomicLoad(&chunk_lo);
        chunk_base = select(NO_KEY, lo, atomicLoad(&chunk_hi) - lo < SCAN_CLASSES);
    }
    let base = workgroupUniformLoad(&chunk_base);
    if (base == NO_KEY) {
        chunk_layer[lid] = l;
        workgroupBarrier();
        if (lid == 0u) {
            rank_serial(count);
        }
        cursor_barrier();
        return;
    }
    let c = l - base;
    var one = vec4<u32>(0u);
    if (valid) {
        one[c / 3u] = 1u << (10u * (c % 3u));
    }
    var v = one;
    class_sum[lid] = v;
    workgroupBarrier();
    for (var h = 1u; h < WG; h = h << 1u) {
        var add = vec4<u32>(0u);
        if (lid >= h) {
            add = class_sum[lid - h];
        }
        workgroupBarrier();
        v = v + add;
        class_sum[lid] = v;
        workgroupBarrier();
    }
    if (valid) {
        let before = v - one;
        chunk_dst[lid] = cursor_load(l) + ((before[c / 3u] >> (10u * (c % 3u))) & 1023u);
    }
    cursor_barrier();
    // The last entry holds the chunk's totals.
    if (lid < SCAN_CLASSES) {
        let total = (class_sum[WG - 1u][lid / 3u] >> (10u * (lid % 3u))) & 1023u;
        if (total > 0u) {
            cursor_add(base + lid, total);
        }
    }
    cursor_barrier();
}

// Zeroes the cursors (when `zero`), then counts the particles of chunks
// [c0, c1) into their cells' cursors and adds up the multi-cell jumps.
fn count_chunks(t: u32, lid: u32, c0: u32, c1: u32, zero: bool) {
    let n = run.n;
    let base = t * n;
    if (zero) {
        for (var l = lid; l < run.m; l = l + WG) {
            cursor_store(l, 0u);
        }
    }
    cursor_barrier();
    var my_jumps = 0u;
    let end = min(c1 * WG, n);
    var old = 0u;
    for (var i = c0 * WG + lid; i < end; i = i + WG) {
        if (OLD_FROM_OFFSETS) {
            old = old_cell_after(t, i, old);
        } else {
            old = cell_index[base + i];
        }
        let lj = cell_and_jump(particle(base + i), base + i, old);
        my_jumps = my_jumps + lj.y;
        cursor_add(lj.x, 1u);
    }
    if (my_jumps > 0u) {
        atomicAdd(&jumps[t], my_jumps);
    }
    workgroupBarrier();
    storageBarrier();
}

// BIN_COUNTED: the last collide counted this bin's cells into gcursor (its
// STREAM_NEXT); with the cursors in workgroup memory they are copied there
// (with GLOBAL_CURSORS they are in place, and the host skips the BIN_COUNT
// parts).
fn take_counts(lid: u32) {
    if (!GLOBAL_CURSORS) {
        for (var l = lid; l < run.m; l = l + WG) {
            atomicStore(&cursor[l], atomicLoad(&gcursor[cbase + l]));
        }
    }
    cursor_barrier();
}

// Exclusive scan of the counts into the offsets and the write cursors:
// each invocation sums a contiguous segment of cells.
fn scan(t: u32, lid: u32) {
    let m = run.m;
    let obase = t * (m + 1u);
    let seg = (m + WG - 1u) / WG;
    let l0 = min(lid * seg, m);
    let l1 = min(l0 + seg, m);
    var s = 0u;
    for (var l = l0; l < l1; l = l + 1u) {
        s = s + cursor_load(l);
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
        let c = cursor_load(l);
        offsets[obase + l] = run_sum;
        cursor_store(l, run_sum);
        run_sum = run_sum + c;
    }
    cursor_barrier();
}

// Stable scatter of chunks [c0, c1), one chunk of WG particles at a time.
fn scatter_chunks(t: u32, lid: u32, c0: u32, c1: u32) {
    let n = run.n;
    let base = t * n;
    for (var c = c0; c < c1; c = c + 1u) {
        let i = c * WG + lid;
        let valid = i < n;
        var p = vec4<f32>(0.0);
        var q = vec2<f32>(0.0);
        var l = 0xffffffffu;
        if (valid) {
            p = particle(base + i);
            if (run.dims == 3u) {
                q = yz_src[base + i];
                l = box_index(box_coordinates(p.x, q));
            } else {
                l = layer_of(p.x);
            }
        }
        if (SCATTER == 2u) {
            rank_sorted(lid, valid, l);
        } else if (SCATTER == 3u) {
            rank_scan(lid, valid, l, min(WG, n - c * WG));
        } else {
            chunk_layer[lid] = l;
            workgroupBarrier();
            if (lid == 0u) {
                rank_serial(min(WG, n - c * WG));
            }
            cursor_barrier();
        }
        if (valid) {
            let j = chunk_dst[lid];
            dst[base + j] = p;
            if (!OLD_FROM_OFFSETS) {
                cell_index[base + j] = l;
            }
            if (run.eta_t > 0.0) {
                spin_dst[base + j] = spin_src[base + i];
            }
            if (run.dims == 3u) {
                yz_dst[base + j] = q;
            }
            if (MIXED) {
                kind_dst[base + j] = kind_src[base + i];
            }
        }
        workgroupBarrier();
    }
}

@compute @workgroup_size(256)
fn bin(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_id) lid3: vec3<u32>) {
    let t = wid.x;
    let lid = lid3.x;
    cbase = t * run.m;
    let chunks = (run.n + WG - 1u) / WG;
    switch (part.phase) {
        case BIN_ALL: {
            if ((stp.flags & BIN_COUNTED) != 0u) {
                take_counts(lid);
            } else {
                count_chunks(t, lid, 0u, chunks, true);
            }
            scan(t, lid);
            scatter_chunks(t, lid, 0u, chunks);
        }
        case BIN_COUNT: {
            count_chunks(t, lid, part.first, part.end, part.first == 0u);
        }
        case BIN_SCAN: {
            scan(t, lid);
        }
        default: {
            scatter_chunks(t, lid, part.first, part.end);
        }
    }
}
