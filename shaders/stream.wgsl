// Stage `stream` (CPU twin: src/cpu/stream.rs): exact free flight over τ,
//   w ← w e^{γτ} (as w + w (e^{γτ} − 1)),  x ← x + w_x (e^{γτ} − 1)/γ,
//   x wrapped into [0, L_x) (in a box y and z likewise, each moved with its
//   velocity before it grows); rough spheres' spins grow with w;
// with STREAM_SHEAR the uniform shear's exact flight w_x −= strain · w_y
// (docs/method.md §13, CPU twin `cpu::shear`),
// and, with the white-noise thermostat, the kicks
//   w ← w + √(ξ²τ) (n1, n2, n3),  n from block kick_block of (Kick, step, t, i)
//   (disks, DISKS: n3 = 0, w_z stays 0).
// A mixture (MIXED; stored w = √m v): particle i of species k drifts by
// drift/√m_k and is kicked by kick_sd/√m_k (every momentum gets the same
// variance ξ²τ), 1/√m_k from the species table.
// One invocation per particle; workgroup grid (⌈N/STREAM_WORKGROUP⌉,
// trajectories). STREAM_MOVE, STREAM_GROW, STREAM_SHEAR and STREAM_KICK are the
// generated flag bits.
// Uses shared/params.wgsl, shared/flight.wgsl and shared/rng.wgsl.

@group(0) @binding(0) var<uniform> run: RunParams;
@group(0) @binding(1) var<uniform> stp: StepParams;
@group(0) @binding(2) var<storage, read_write> particles: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read_write> spins: array<vec4<f32>>;
// A box's (y, z) (a stand-in otherwise).
@group(0) @binding(4) var<storage, read_write> yz: array<vec2<f32>>;
// A mixture's species index per particle and its table (shared/params.wgsl's
// RunParams.species; stand-ins for one component).
@group(0) @binding(5) var<storage, read> kinds: array<u32>;
@group(0) @binding(6) var<storage, read> table: array<vec4<f32>>;
override MIXED: bool = false;
override DISKS: bool = false;

@compute @workgroup_size(STREAM_WORKGROUP)
fn stream(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    let t = gid.y;
    if (i >= run.n) {
        return;
    }
    let idx = t * run.n + i;
    let p0 = particles[idx];
    var drift = stp.drift;
    var kick_sd = stp.kick_sd;
    if (MIXED) {
        let r = table[kinds[idx]].x;
        drift = drift * r;
        kick_sd = kick_sd * r;
    }
    let mv = (stp.flags & STREAM_MOVE) != 0u;
    // A sheared box: (x, y) through its Lees–Edwards boundaries.
    let sheared_box = mv && run.dims == 3u && (stp.flags & STREAM_SHEAR) != 0u;
    var p = flight(p0, mv && !sheared_box, (stp.flags & STREAM_GROW) != 0u, drift, stp.growth_m1);
    if (mv && run.dims == 3u) {
        // y and z move with the velocities from before they grow.
        let q = yz[idx];
        var y = 0.0;
        if (sheared_box) {
            let xy = lees_edwards(p0.x, q.x, p0.y, p0.z, drift);
            p.x = xy.x;
            y = xy.y;
        } else {
            y = moved(q.x, p0.z, drift, run.length_y);
        }
        yz[idx] = vec2<f32>(y, moved(q.y, p0.w, drift, run.length_z));
    }
    if ((stp.flags & STREAM_GROW) != 0u) {
        if (run.eta_t > 0.0) {
            let s = spins[idx];
            spins[idx] = vec4<f32>(s.xyz + s.xyz * stp.growth_m1, 0.0);
        }
    }
    if ((stp.flags & STREAM_SHEAR) != 0u) {
        p = vec4<f32>(p.x, p.y - stp.strain * p.z, p.z, p.w);
    }
    if ((stp.flags & STREAM_KICK) != 0u) {
        let r = rng_block(PURPOSE_KICK, stp.step, run.first_trajectory + t, i, stp.kick_block);
        let ab = normal_pair(r.x, r.y);
        let c = normal_pair(r.z, r.w);
        p = vec4<f32>(p.x, p.yzw + kick_sd * vec3<f32>(ab, select(c.x, 0.0, DISKS)));
    }
    particles[idx] = p;
}
