// ---- 10_math.wgsl: f32 helpers of the kernels (no CPU twin: the CPU works in f64) ----------
//
// Compensated (two-float) sums keep positions and velocities, and the error integrals of the
// metrics, to ~1e-14 relative although every operation is f32: a state value is a pair
// (hi, lo) with hi + lo its value and |lo| ≤ ulp(hi)/2 (Knuth's two-sum, adds only, so FMA
// contraction cannot break it). sin/cos/expm1 are written out because the Vulkan precision
// rules allow the built-in sin/cos an absolute error of 2^-11.

// (hi, lo) + d, renormalized.
fn two_add(x: vec2<f32>, d: f32) -> vec2<f32> {
    let b = d + x.y;
    let s = x.x + b;
    let bb = s - x.x;
    let err = (x.x - (s - bb)) + (b - bb);
    return vec2<f32>(s, err);
}

// a + b as an exact pair (Knuth's two-sum).
fn two_sum(a: f32, b: f32) -> vec2<f32> {
    let s = a + b;
    let bb = s - a;
    return vec2<f32>(s, (a - (s - bb)) + (b - bb));
}

// Value of a pair rounded to f32.
fn val(x: vec2<f32>) -> f32 {
    return x.x + x.y;
}

// Difference a − b of two pairs (exact for the hi parts when they are close: Sterbenz).
fn pair_diff(a: vec2<f32>, b: vec2<f32>) -> f32 {
    return (a.x - b.x) + (a.y - b.y);
}

// NaN or ±inf (exponent bits all ones), robust against compilers that fold x != x.
fn non_finite(x: f32) -> bool {
    return (bitcast<u32>(x) & 0x7f800000u) == 0x7f800000u;
}

// Rust's f64::round: half away from zero (WGSL's round() rounds half to even).
fn round_away(x: f32) -> f32 {
    return sign(x) * floor(abs(x) + 0.5);
}

// sin and cos of x (rad): Cody–Waite reduction by π/2 in three parts, then the minimax
// polynomials of Cephes' sinf/cosf on [−π/4, π/4] (≈ 1 ulp for |x| < 1e4).
fn sin_cos(x: f32) -> vec2<f32> {
    let j = round_away(x * 0.63661977236758134);
    let r = ((x - j * 1.5703125) - j * 4.8375129699707031e-4) - j * 7.5497899548918821e-8;
    let z = r * r;
    let s = r + r * z * (-1.6666654611e-1 + z * (8.3321608736e-3 + z * (-1.9515295891e-4)));
    let c = 1.0 - 0.5 * z + z * z * (4.166664568298827e-2 + z * (-1.388731625493765e-3 + z * 2.443315711809948e-5));
    let q = i32(j) & 3;
    if q == 0 {
        return vec2<f32>(s, c);
    } else if q == 1 {
        return vec2<f32>(c, -s);
    } else if q == 2 {
        return vec2<f32>(-s, -c);
    }
    return vec2<f32>(-c, s);
}

// e^x − 1 without cancellation (Taylor to x^8 for |x| < 0.5, else exp(x) − 1).
fn expm1(x: f32) -> f32 {
    if abs(x) < 0.5 {
        return x * (1.0 + x * (0.5 + x * (1.6666667e-1 + x * (4.1666668e-2 + x * (8.3333338e-3
            + x * (1.3888889e-3 + x * (1.9841270e-4 + x * 2.4801587e-5)))))));
    }
    return exp(x) - 1.0;
}
