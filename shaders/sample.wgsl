// Stage `sample` (CPU twin: src/cpu/sample.rs): per (trajectory, cell) sums
// in f32, which the host adds up in f64: count, Σ w, Σ w²/2, Σ |w|⁴, and
// for rough spheres Σ s², Σ s⁴, Σ |w|² s².
// One workgroup of 64 per cell; grid (M, trajectories).
// Uses shared/params.wgsl.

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

@group(0) @binding(0) var<uniform> run: RunParams;
@group(0) @binding(2) var<storage, read> particles: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read> offsets: array<u32>;
@group(0) @binding(4) var<storage, read_write> out: array<CellSample>;
@group(0) @binding(5) var<storage, read> spins: array<vec4<f32>>;

const WG: u32 = 64u;
var<workgroup> part: array<vec4<f32>, WG>;
var<workgroup> part4: array<f32, WG>;
// (Σ s², Σ s⁴, Σ |w|² s²) of rough spheres.
var<workgroup> parts: array<vec3<f32>, WG>;

@compute @workgroup_size(64)
fn sample(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_id) lid3: vec3<u32>) {
    let l = wid.x;
    let t = wid.y;
    let lid = lid3.x;
    let o = t * (run.m + 1u) + l;
    let a = t * run.n + offsets[o];
    let n = offsets[o + 1u] - offsets[o];
    var s = vec4<f32>(0.0);
    var s4 = 0.0;
    var sp = vec3<f32>(0.0);
    let rough = run.eta_t > 0.0;
    for (var k = lid; k < n; k = k + WG) {
        let w = particles[a + k].yzw;
        let w2 = dot(w, w);
        s = s + vec4<f32>(w, 0.5 * w2);
        s4 = s4 + w2 * w2;
        if (rough) {
            let q = spins[a + k].xyz;
            let q2 = dot(q, q);
            sp = sp + vec3<f32>(q2, q2 * q2, w2 * q2);
        }
    }
    part[lid] = s;
    part4[lid] = s4;
    parts[lid] = sp;
    workgroupBarrier();
    for (var h = WG / 2u; h > 0u; h = h / 2u) {
        if (lid < h) {
            part[lid] = part[lid] + part[lid + h];
            part4[lid] = part4[lid] + part4[lid + h];
            parts[lid] = parts[lid] + parts[lid + h];
        }
        workgroupBarrier();
    }
    if (lid == 0u) {
        let q = parts[0];
        out[t * run.m + l] = CellSample(part[0].xyz, part[0].w, part4[0], n, q.x, q.y, q.z, 0u, 0u, 0u);
    }
}
