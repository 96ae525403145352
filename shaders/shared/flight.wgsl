// The free flight of `stream` (CPU twin: src/cpu/stream.rs), shared by
// stream.wgsl and by bin.wgsl's fused variant (STREAM_FUSED), so that both
// move a particle with the same arithmetic. Uses the including kernel's
// `run` and `stp`.

// x + w·drift wrapped into [0, length): `Slabs::moved`.
fn moved(x0: f32, w: f32, drift: f32, length: f32) -> f32 {
    var x = x0 + w * drift;
    if (x < 0.0 || x >= length) {
        x = x - floor(x / length) * length;
        if (x >= length || x < 0.0) {
            x = 0.0;
        }
    }
    return x;
}

// A particle (x, w) after the flight the step's flags ask for: x moved
// with w, then w grown by e^{γτ} (as w + w (e^{γτ} − 1)).
fn flown(p0: vec4<f32>) -> vec4<f32> {
    var p = p0;
    if ((stp.flags & STREAM_MOVE) != 0u) {
        p.x = moved(p.x, p.y, stp.drift, run.length);
    }
    if ((stp.flags & STREAM_GROW) != 0u) {
        p = vec4<f32>(p.x, p.yzw + p.yzw * stp.growth_m1);
    }
    return p;
}
