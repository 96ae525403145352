// Stage `sample` (CPU twin: src/cpu/sample.rs): per (trajectory, cell) sums
// in f32, which the host adds up in f64: count, Σ w, Σ w²/2, Σ |w|⁴, and
// for rough spheres Σ s², Σ s⁴, Σ |w|² s².
// One workgroup of 64 per cell; grid (M, trajectories).
// REDUCE (the host's variant GRANWGPU_SAMPLE_REDUCE=1, for a sample that
// needs no per-cell sums): one workgroup per trajectory instead, grid
// (1, trajectories), adding up the whole trajectory's particles and its
// cells' tallies (collisions, losses, g_max raises) into one TrajSums, each
// float sum compensated (hi + lo: every addition's rounding error, by
// TwoSum, kept in lo), so that the host reads T records instead of T M and
// the sums are as exact as the host's f64 ones. A non-finite w² records the
// trajectory's first such particle; its cell, found from the offsets, is
// what the host's divergence error names.
// A mixture (MIXED): the same sums per species of each cell (no spins: rough
// mixtures are refused), at (trajectory, cell, species), one pass over the
// cell per species; the host weights them with the masses. (REDUCE is not
// used for mixtures.)
// SHEAR (a sheared gas, docs/method.md §13): each cell's Σ w_a w_b (xx, yy,
// zz, xy, xz, yz), Σ w_a³ and Σ w_a⁴ (STRESS_SUMS in all) into `stress` as
// well, which the host takes about the trajectory's mean velocity.
// Uses shared/params.wgsl and shared/offsets.wgsl.

// Twin of `granwgpu::gpu::params::CellSample`.
struct CellSample {
    momentum: vec3<f32>,
    kinetic: f32,
    w4: f32,
    count: u32,
    s2: f32,
    s4: f32,
    w2s2: f32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

// Twin of `granwgpu::gpu::params::TrajSums`: (hi, lo) of Σ w (3), Σ w²/2,
// Σ |w|⁴, Σ s², Σ s⁴, Σ |w|² s², Σ loss, Σ rotational loss; collisions and
// raises as 64-bit (lo, hi) counts; the cell of the first particle with a
// non-finite w² (0xffffffff: none).
struct TrajSums {
    sums: array<vec2<f32>, 10>,
    collisions: vec2<u32>,
    raises: vec2<u32>,
    bad_cell: u32,
    _pad0: u32,
}

@group(0) @binding(0) var<uniform> run: RunParams;
@group(0) @binding(2) var<storage, read> particles: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read> offsets: array<u32>;
@group(0) @binding(4) var<storage, read_write> out: array<CellSample>;
@group(0) @binding(5) var<storage, read> spins: array<vec4<f32>>;
@group(0) @binding(6) var<storage, read_write> reduced: array<TrajSums>;
// The per-cell tallies that REDUCE adds up (cleared by the host after each sample).
@group(0) @binding(7) var<storage, read> collisions: array<u32>;
@group(0) @binding(8) var<storage, read> loss: array<f32>;
@group(0) @binding(9) var<storage, read> raises: array<u32>;
// A mixture's species index per particle (a stand-in otherwise).
@group(0) @binding(10) var<storage, read> kinds: array<u32>;
override MIXED: bool = false;
// A sheared gas's 6 stress sums per (trajectory, cell) (a stand-in otherwise).
@group(0) @binding(11) var<storage, read_write> stress: array<f32>;
override SHEAR: bool = false;
override STRESS_LEN: u32 = select(1u, 64u, SHEAR);
var<workgroup> part_diag: array<vec3<f32>, STRESS_LEN>;
var<workgroup> part_off: array<vec3<f32>, STRESS_LEN>;
var<workgroup> part_cube: array<vec3<f32>, STRESS_LEN>;
var<workgroup> part_quart: array<vec3<f32>, STRESS_LEN>;

override REDUCE: bool = false;
override RED_LEN: u32 = select(1u, 64u, REDUCE);
const FIELDS: u32 = 10u;
var<workgroup> red: array<array<vec2<f32>, 10>, RED_LEN>;
var<workgroup> red_counts: array<vec4<u32>, RED_LEN>;
var<workgroup> red_bad: atomic<u32>;

// (hi, lo) + x with hi + x's rounding error added to lo (Knuth's TwoSum;
// the multiplies by run.one keep a compiler that treats floats as real
// numbers, as Mesa's does, from folding the error to 0).
fn add_compensated(a: vec2<f32>, x: f32) -> vec2<f32> {
    let s = (a.x + x) * run.one;
    let bb = (s - a.x) * run.one;
    let err = (a.x - (s - bb)) + (x - bb);
    return vec2<f32>(s, a.y + err);
}

fn add_pair(a: vec2<f32>, b: vec2<f32>) -> vec2<f32> {
    let c = add_compensated(a, b.x);
    return vec2<f32>(c.x, c.y + b.y);
}

// (lo, hi) 64-bit count + x.
fn add_count(a: vec2<u32>, x: u32) -> vec2<u32> {
    let lo = a.x + x;
    return vec2<u32>(lo, a.y + select(0u, 1u, lo < a.x));
}

fn add_counts(a: vec2<u32>, b: vec2<u32>) -> vec2<u32> {
    let c = add_count(a, b.x);
    return vec2<u32>(c.x, c.y + b.y);
}

// The cell of trajectory t that holds its particle k (0xffffffff: none).
fn bad_cell(t: u32, k: u32) -> u32 {
    if (k == 0xffffffffu) {
        return k;
    }
    return cell_of_particle(t, k);
}

// REDUCE: trajectory t's TrajSums, by the 64 invocations of its workgroup.
fn reduce(t: u32, lid: u32) {
    if (lid == 0u) {
        atomicStore(&red_bad, 0xffffffffu);
    }
    workgroupBarrier();
    var f: array<vec2<f32>, 10>;
    let rough = run.eta_t > 0.0;
    for (var k = lid; k < run.n; k = k + WG) {
        let w = particles[t * run.n + k].yzw;
        let w2 = dot(w, w);
        f[0] = add_compensated(f[0], w.x);
        f[1] = add_compensated(f[1], w.y);
        f[2] = add_compensated(f[2], w.z);
        f[3] = add_compensated(f[3], 0.5 * w2);
        f[4] = add_compensated(f[4], w2 * w2);
        if (rough) {
            let q = spins[t * run.n + k].xyz;
            let q2 = dot(q, q);
            f[5] = add_compensated(f[5], q2);
            f[6] = add_compensated(f[6], q2 * q2);
            f[7] = add_compensated(f[7], w2 * q2);
        }
        // Not finite: NaN fails the comparison, ±inf exceeds the largest f32.
        if (!(abs(w2) <= 3.4028234e38)) {
            atomicMin(&red_bad, k);
        }
    }
    var counts = vec4<u32>(0u);
    for (var l = lid; l < run.m; l = l + WG) {
        let cell = t * run.m + l;
        f[8] = add_compensated(f[8], loss[cell]);
        if (rough) {
            f[9] = add_compensated(f[9], loss[run.trajectories * run.m + cell]);
        }
        let c = add_count(counts.xy, collisions[cell]);
        let r = add_count(counts.zw, raises[cell]);
        counts = vec4<u32>(c, r);
    }
    red[lid] = f;
    red_counts[lid] = counts;
    workgroupBarrier();
    for (var h = WG / 2u; h > 0u; h = h / 2u) {
        if (lid < h) {
            for (var q = 0u; q < FIELDS; q = q + 1u) {
                red[lid][q] = add_pair(red[lid][q], red[lid + h][q]);
            }
            let a = red_counts[lid];
            let b = red_counts[lid + h];
            red_counts[lid] = vec4<u32>(add_counts(a.xy, b.xy), add_counts(a.zw, b.zw));
        }
        workgroupBarrier();
    }
    if (lid == 0u) {
        let c = red_counts[0];
        reduced[t] = TrajSums(red[0], c.xy, c.zw, bad_cell(t, atomicLoad(&red_bad)), 0u);
    }
}

const WG: u32 = 64u;
var<workgroup> part: array<vec4<f32>, WG>;
var<workgroup> part4: array<f32, WG>;
// (Σ s², Σ s⁴, Σ |w|² s²) of rough spheres.
var<workgroup> parts: array<vec3<f32>, WG>;
override COUNT_LEN: u32 = select(1u, WG, MIXED);
var<workgroup> part_count: array<u32, COUNT_LEN>;

// MIXED: cell l's sums of each species q at out[(t M + l) K + q].
fn sample_species(t: u32, l: u32, lid: u32) {
    let o = t * (run.m + 1u) + l;
    let a = t * run.n + offsets[o];
    let n = offsets[o + 1u] - offsets[o];
    for (var q = 0u; q < run.species; q = q + 1u) {
        var s = vec4<f32>(0.0);
        var s4 = 0.0;
        var c = 0u;
        for (var k = lid; k < n; k = k + WG) {
            if (kinds[a + k] == q) {
                let w = particles[a + k].yzw;
                let w2 = dot(w, w);
                s = s + vec4<f32>(w, 0.5 * w2);
                s4 = s4 + w2 * w2;
                c = c + 1u;
            }
        }
        part[lid] = s;
        part4[lid] = s4;
        part_count[lid] = c;
        workgroupBarrier();
        for (var h = WG / 2u; h > 0u; h = h / 2u) {
            if (lid < h) {
                part[lid] = part[lid] + part[lid + h];
                part4[lid] = part4[lid] + part4[lid + h];
                part_count[lid] = part_count[lid] + part_count[lid + h];
            }
            workgroupBarrier();
        }
        if (lid == 0u) {
            let at = (t * run.m + l) * run.species + q;
            out[at] = CellSample(part[0].xyz, part[0].w, part4[0], part_count[0], 0.0, 0.0, 0.0, 0u, 0u, 0u);
        }
        workgroupBarrier();
    }
}

@compute @workgroup_size(64)
fn sample(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_id) lid3: vec3<u32>) {
    let l = wid.x;
    let t = wid.y;
    let lid = lid3.x;
    if (REDUCE) {
        reduce(t, lid);
        return;
    }
    if (MIXED) {
        sample_species(t, l, lid);
        return;
    }
    let o = t * (run.m + 1u) + l;
    let a = t * run.n + offsets[o];
    let n = offsets[o + 1u] - offsets[o];
    var s = vec4<f32>(0.0);
    var s4 = 0.0;
    var sp = vec3<f32>(0.0);
    var diag = vec3<f32>(0.0);
    var off = vec3<f32>(0.0);
    var cube = vec3<f32>(0.0);
    var quart = vec3<f32>(0.0);
    let rough = run.eta_t > 0.0;
    for (var k = lid; k < n; k = k + WG) {
        let w = particles[a + k].yzw;
        let w2 = dot(w, w);
        s = s + vec4<f32>(w, 0.5 * w2);
        s4 = s4 + w2 * w2;
        if (SHEAR) {
            diag = diag + w * w;
            off = off + vec3<f32>(w.x * w.y, w.x * w.z, w.y * w.z);
            cube = cube + w * w * w;
            quart = quart + (w * w) * (w * w);
        }
        if (rough) {
            let q = spins[a + k].xyz;
            let q2 = dot(q, q);
            sp = sp + vec3<f32>(q2, q2 * q2, w2 * q2);
        }
    }
    part[lid] = s;
    part4[lid] = s4;
    parts[lid] = sp;
    if (SHEAR) {
        part_diag[lid] = diag;
        part_off[lid] = off;
        part_cube[lid] = cube;
        part_quart[lid] = quart;
    }
    workgroupBarrier();
    for (var h = WG / 2u; h > 0u; h = h / 2u) {
        if (lid < h) {
            part[lid] = part[lid] + part[lid + h];
            part4[lid] = part4[lid] + part4[lid + h];
            parts[lid] = parts[lid] + parts[lid + h];
            if (SHEAR) {
                part_diag[lid] = part_diag[lid] + part_diag[lid + h];
                part_off[lid] = part_off[lid] + part_off[lid + h];
                part_cube[lid] = part_cube[lid] + part_cube[lid + h];
                part_quart[lid] = part_quart[lid] + part_quart[lid + h];
            }
        }
        workgroupBarrier();
    }
    if (SHEAR && lid == 0u) {
        let at = STRESS_SUMS * (t * run.m + l);
        let d = part_diag[0];
        let o = part_off[0];
        let c = part_cube[0];
        let q = part_quart[0];
        stress[at] = d.x;
        stress[at + 1u] = d.y;
        stress[at + 2u] = d.z;
        stress[at + 3u] = o.x;
        stress[at + 4u] = o.y;
        stress[at + 5u] = o.z;
        stress[at + 6u] = c.x;
        stress[at + 7u] = c.y;
        stress[at + 8u] = c.z;
        stress[at + 9u] = q.x;
        stress[at + 10u] = q.y;
        stress[at + 11u] = q.z;
    }
    if (lid == 0u) {
        let q = parts[0];
        out[t * run.m + l] = CellSample(part[0].xyz, part[0].w, part4[0], n, q.x, q.y, q.z, 0u, 0u, 0u);
    }
}
