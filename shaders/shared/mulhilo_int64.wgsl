// (high, low) words of the 64-bit product a·b by a 64-bit multiply (the
// shader-int64 feature; the same words as shared/mulhilo.wgsl).
fn mulhilo(a: u32, b: u32) -> vec2<u32> {
    let p = u64(a) * u64(b);
    return vec2<u32>(u32(p >> 32u), u32(p));
}
