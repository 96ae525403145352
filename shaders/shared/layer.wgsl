// The layer l = min(⌊x/Δx⌋, M − 1) of a position x: `Slabs::cell_of`. Used by
// bin (where it sorts) and collide (STREAM_NEXT: where it counts the next
// bin's cells), the same arithmetic in both, so that the counts are the
// scatter's.
fn layer_of(x: f32) -> u32 {
    return min(u32(x * run.inv_dx), run.m - 1u);
}
