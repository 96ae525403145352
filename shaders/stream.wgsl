// Stage `stream` (CPU twin: src/cpu/stream.rs): exact free flight over τ,
//   w ← w e^{γτ} (as w + w (e^{γτ} − 1)),  x ← x + w_x (e^{γτ} − 1)/γ,
//   x wrapped into [0, L_x).
// One invocation per particle; workgroup grid (⌈N/STREAM_WORKGROUP⌉,
// trajectories). STREAM_MOVE and STREAM_GROW are the generated flag bits.
// Uses shared/params.wgsl.

@group(0) @binding(0) var<uniform> run: RunParams;
@group(0) @binding(1) var<uniform> stp: StepParams;
@group(0) @binding(2) var<storage, read_write> particles: array<vec4<f32>>;

@compute @workgroup_size(STREAM_WORKGROUP)
fn stream(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    let t = gid.y;
    if (i >= run.n) {
        return;
    }
    let idx = t * run.n + i;
    var p = particles[idx];
    if ((stp.flags & STREAM_MOVE) != 0u) {
        var x = p.x + p.y * stp.drift;
        if (x < 0.0 || x >= run.length) {
            x = x - floor(x / run.length) * run.length;
            if (x >= run.length || x < 0.0) {
                x = 0.0;
            }
        }
        p.x = x;
    }
    if ((stp.flags & STREAM_GROW) != 0u) {
        p = vec4<f32>(p.x, p.yzw + p.yzw * stp.growth_m1);
    }
    particles[idx] = p;
}
