// The free flight of `stream` (CPU twin: src/cpu/stream.rs), shared by
// stream.wgsl, bin.wgsl's fused variant (STREAM_FUSED) and collide.wgsl's
// (STREAM_NEXT), so that all move a particle with the same arithmetic.
// Uses the including kernel's `run` and `stp`.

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

// (x, y) of a sheared box's particle after a flight over τ = `drift` with
// peculiar velocity (wx, wy), through Lees–Edwards boundaries in y
// (`LeesEdwards::moved`): x + wx τ + a τ (y − L_y/2), y + wy τ, a crossing
// of y by k periods shifting x by −k δ, both wrapped.
fn lees_edwards(x: f32, y: f32, wx: f32, wy: f32, drift: f32) -> vec2<f32> {
    var x1 = x + wx * drift + stp.strain * (y - 0.5 * run.length_y);
    var y1 = y + wy * drift;
    if (y1 < 0.0 || y1 >= run.length_y) {
        var k = floor(y1 / run.length_y);
        y1 = y1 - k * run.length_y;
        if (y1 >= run.length_y) {
            y1 = 0.0;
            k = k + 1.0;
        } else if (y1 < 0.0) {
            y1 = 0.0;
        }
        x1 = x1 - k * stp.shift;
    }
    return vec2<f32>(moved(x1, 0.0, 0.0, run.length), y1);
}

// A particle (x, w) after a flight: x moved with w by `drift` (when
// `mv`), then w grown by e^{γτ} (as w + w (e^{γτ} − 1), when `grow`).
fn flight(p0: vec4<f32>, mv: bool, grow: bool, drift: f32, growth_m1: f32) -> vec4<f32> {
    var p = p0;
    if (mv) {
        p.x = moved(p.x, p.y, drift, run.length);
    }
    if (grow) {
        p = vec4<f32>(p.x, p.yzw + p.yzw * growth_m1);
    }
    return p;
}

// The flight the step's flags ask for (STREAM_MOVE, STREAM_GROW).
fn flown(p: vec4<f32>) -> vec4<f32> {
    return flight(p, (stp.flags & STREAM_MOVE) != 0u, (stp.flags & STREAM_GROW) != 0u, stp.drift, stp.growth_m1);
}

// The next step's flight (NEXT_MOVE, NEXT_GROW), which a collide with
// STREAM_NEXT applies.
fn flown_next(p: vec4<f32>) -> vec4<f32> {
    return flight(p, (stp.flags & NEXT_MOVE) != 0u, (stp.flags & NEXT_GROW) != 0u, stp.next_drift, stp.next_growth_m1);
}
