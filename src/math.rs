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
