// The cell c of trajectory t that holds its sorted particle i:
// offsets[c] ≤ i < offsets[c + 1], by bisection (at most log₂ M loads) of the
// kernel's `offsets` (M + 1 per trajectory). Used by bin (a particle's old
// cell) and sample (the cell of a non-finite particle).
fn cell_of_particle(t: u32, i: u32) -> u32 {
    let o = t * (run.m + 1u);
    var lo = 0u;
    var hi = run.m;
    while (hi - lo > 1u) {
        let mid = (lo + hi) / 2u;
        if (offsets[o + mid] <= i) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    return lo;
}
