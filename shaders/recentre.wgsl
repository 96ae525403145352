// Stage `recentre` (CPU twin: src/cpu/recentre.rs): subtract the
// centre-of-mass velocity W = Σ w / N of each trajectory. One workgroup of 256
// per trajectory; the sum is reduced in f32 through workgroup memory.
// Uses shared/params.wgsl.

@group(0) @binding(0) var<uniform> run: RunParams;
@group(0) @binding(2) var<storage, read_write> particles: array<vec4<f32>>;

const WG: u32 = 256u;
var<workgroup> part: array<vec3<f32>, WG>;

@compute @workgroup_size(256)
fn recentre(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_id) lid3: vec3<u32>) {
    let t = wid.x;
    let lid = lid3.x;
    let base = t * run.n;
    var s = vec3<f32>(0.0);
    for (var i = lid; i < run.n; i = i + WG) {
        s = s + particles[base + i].yzw;
    }
    part[lid] = s;
    workgroupBarrier();
    for (var h = WG / 2u; h > 0u; h = h / 2u) {
        if (lid < h) {
            part[lid] = part[lid] + part[lid + h];
        }
        workgroupBarrier();
    }
    let w = part[0] / f32(run.n);
    for (var i = lid; i < run.n; i = i + WG) {
        let p = particles[base + i];
        particles[base + i] = vec4<f32>(p.x, p.yzw - w);
    }
}
