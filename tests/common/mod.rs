//! Scenarios shared by the integration tests.

/// A small spinning case (0.5 m, 6 nodes, soft links): full deployment in
/// 14.3 s of simulated time, well under a second of wall time.
pub const SMALL: &str = r#"
name = "small"
[thread]
length = 0.5
linear_density = 0.000735
tip_mass = 0.0005
nodes = 6
stiffness = 1e3
damping = 1e-3
[bobbin]
radius = 0.01
rate = 3.5
[spacecraft]
inertia = 0.004
spin_rate = 6.0
hub_offset = 0.05
[metrics]
amplitude_window = 2.0
"#;
