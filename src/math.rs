//! Scalar and vector types used throughout the simulator.
//!
//! All physics is carried in SI units with `f64`; the frame is the bobbin frame
//! `XYZ` of MODEL.md §2 (or the body frame `X1Y1Z1` of §8, whose axes coincide).

/// The real number type of the simulator.
pub type Real = f64;

/// A 3-vector in the bobbin (body) frame.
pub type Vec3 = nalgebra::Vector3<Real>;

/// A 3×3 matrix (the blocks of the chain's Jacobian).
pub type Mat3 = nalgebra::Matrix3<Real>;

/// `z` component of `a × b`: the torque (or angular momentum) about an axis
/// parallel to `Z`.
#[inline(always)]
pub fn cross_z(a: &Vec3, b: &Vec3) -> Real {
    a.x * b.y - a.y * b.x
}

/// `|v|` without overflow or underflow in the squares (`v` scaled by its
/// largest component first).
pub fn stable_norm(v: &Vec3) -> Real {
    let largest = v.amax();
    if largest == 0.0 || !largest.is_finite() {
        return largest;
    }
    largest * (v / largest).norm()
}

/// The vector instructions the hot loops are compiled for. Each kernel is
/// compiled twice — for the x86-64 baseline (SSE2, two `f64` lanes) and
/// with AVX (four lanes) — and [`Isa::best`] picks, once, the widest the
/// machine has. Both give bitwise the same results: the same IEEE additions,
/// multiplications, divisions and square roots, lane by lane, and no fused
/// multiply-add (Rust never contracts `a*b + c`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Isa {
    avx: bool,
}

impl Isa {
    /// The baseline of the target: what any machine the binary runs on has.
    pub const BASELINE: Isa = Isa { avx: false };

    /// The widest this machine has.
    pub fn best() -> Isa {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx") {
            return Isa { avx: true };
        }
        Isa::BASELINE
    }

    /// Whether AVX is in use (only ever true where the machine has it).
    #[inline(always)]
    pub fn avx(self) -> bool {
        self.avx
    }
}
