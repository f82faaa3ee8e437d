//! Per-run MCAP recording for Foxglove-style replay: an observer that writes
//! every sample to `runs/<run_id>/states.mcap` (log time = simulated time in
//! ns), one writer per run, zstd chunks, no compression threads.
//!
//! Channels: `/thread/nodes` (`unspool.ThreadNodes`), `/thread/scene`
//! (`foxglove.SceneUpdate`), `/tf` (`foxglove.FrameTransforms`), `/metrics`
//! (`unspool.Metrics`) and, with a spacecraft, `/spacecraft`
//! (`unspool.Spacecraft`). Frames: `world` (inertial, origin on the spin axis)
//! → `body` (turned by ψ about z) → `bobbin` (MODEL.md's frame, at `(L0, 0, 0)`
//! in `body`); without a spacecraft `world` → `bobbin` is the identity.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use foxglove::Encode;
use foxglove::messages::{
    Color, CylinderPrimitive, FrameTransform, FrameTransforms, LinePrimitive, Point3, Pose,
    Quaternion, SceneEntity, SceneUpdate, Timestamp, Vector3, line_primitive,
};

use super::proto::{self, Value};
use super::{AtomicFile, OutputError, PendingRename};
use crate::math::Vec3;
use crate::run::{Observer, ObserverError, RunEnd, Sample};
use crate::scenario::{MODEL_VERSION, Scenario};

/// Points of the drawn bobbin circle.
const CIRCLE_POINTS: usize = 48;

struct Channels {
    nodes: u16,
    scene: u16,
    tf: u16,
    metrics: u16,
    spacecraft: Option<u16>,
}

/// The MCAP writer of one run (an [`Observer`]): the file is created at the
/// run's start and closed, with how the run ended, at its finish.
pub struct McapRecorder {
    path: PathBuf,
    run_id: String,
    resolved: String,
    radius: f64,
    hub_offset: Option<f64>,
    open: Option<OpenFile>,
    buf: Vec<u8>,
    xyz: [Vec<f64>; 6],
    groups: Vec<i32>,
}

/// The file being written.
struct OpenFile {
    writer: mcap::Writer<BufWriter<File>>,
    pending: PendingRename,
    channels: Channels,
    sequence: u32,
}

/// An MCAP error as an error of the file at `path`, with its causes (the OS
/// error of a full disk is the source of the crate's I/O error).
fn mcap_error(path: &Path) -> impl Fn(mcap::McapError) -> OutputError + '_ {
    move |e| {
        let mut message = e.to_string();
        let mut cause = std::error::Error::source(&e);
        while let Some(c) = cause {
            message.push_str(": ");
            message.push_str(&c.to_string());
            cause = c.source();
        }
        OutputError::Mcap {
            path: path.to_path_buf(),
            message,
        }
    }
}

fn timestamp(t: f64) -> Timestamp {
    let ns = (t * 1e9).round().max(0.0) as u64;
    Timestamp::new((ns / 1_000_000_000) as u32, (ns % 1_000_000_000) as u32)
}

fn point(p: &Vec3) -> Point3 {
    Point3 {
        x: p.x,
        y: p.y,
        z: p.z,
    }
}

fn color(r: f64, g: f64, b: f64) -> Color {
    Color { r, g, b, a: 1.0 }
}

fn group_color(group: i32) -> Color {
    match group {
        0 => color(0.55, 0.55, 0.55), // on the bobbin
        1 => color(0.9, 0.1, 0.1),    // the boundary node
        _ => color(0.1, 0.4, 0.95),   // free
    }
}

fn identity() -> Quaternion {
    Quaternion {
        x: 0.0,
        y: 0.0,
        z: 0.0,
        w: 1.0,
    }
}

impl McapRecorder {
    /// The recorder of `scenario`'s run `run_id` into `path`.
    pub fn new(path: &Path, scenario: &Scenario, run_id: &str) -> McapRecorder {
        let n = scenario.model.nodes();
        McapRecorder {
            path: path.to_path_buf(),
            run_id: run_id.to_string(),
            resolved: scenario.resolved_toml(),
            radius: scenario.model.bobbin.radius,
            hub_offset: scenario.model.spacecraft.as_ref().map(|s| s.hub_offset),
            open: None,
            buf: Vec::new(),
            xyz: std::array::from_fn(|_| Vec::with_capacity(n)),
            groups: Vec::with_capacity(n),
        }
    }

    /// Creates the file (under a temporary name) with its schemas and channels.
    fn create(&self) -> Result<OpenFile, OutputError> {
        let path = &self.path;
        let (file, pending) = AtomicFile::create(path)?.into_parts();
        let err = mcap_error(path);
        let mut writer = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .compression_threads(0)
            .profile("")
            .library(format!("unspool {}", env!("CARGO_PKG_VERSION")))
            .create(file)
            .map_err(&err)?;
        let descriptors = proto::file_descriptor_set();
        let no_metadata = BTreeMap::new();
        let mut own = |m: &proto::Message, topic: &str| -> Result<u16, OutputError> {
            let schema = writer
                .add_schema(&m.full_name(), "protobuf", &descriptors)
                .map_err(&err)?;
            writer
                .add_channel(schema, topic, "protobuf", &no_metadata)
                .map_err(&err)
        };
        let nodes = own(&proto::THREAD_NODES, "/thread/nodes")?;
        let metrics = own(&proto::METRICS, "/metrics")?;
        let spacecraft = match self.hub_offset {
            Some(_) => Some(own(&proto::SPACECRAFT, "/spacecraft")?),
            None => None,
        };
        let mut foxglove =
            |schema: Option<foxglove::Schema>, topic: &str| -> Result<u16, OutputError> {
                let schema = schema.expect("foxglove's well-known messages have schemas");
                let id = writer
                    .add_schema(&schema.name, &schema.encoding, &schema.data)
                    .map_err(&err)?;
                writer
                    .add_channel(id, topic, "protobuf", &no_metadata)
                    .map_err(&err)
            };
        let scene = foxglove(SceneUpdate::get_schema(), "/thread/scene")?;
        let tf = foxglove(FrameTransforms::get_schema(), "/tf")?;
        Ok(OpenFile {
            writer,
            pending,
            channels: Channels {
                nodes,
                scene,
                tf,
                metrics,
                spacecraft,
            },
            sequence: 0,
        })
    }

    /// Writes `buf` as a message of `channel` at simulated time `t` [s] into
    /// the file that will be `path`.
    fn write(
        open: &mut OpenFile,
        path: &Path,
        buf: &[u8],
        channel: u16,
        t: f64,
    ) -> Result<(), OutputError> {
        let time = (t * 1e9).round().max(0.0) as u64;
        open.sequence += 1;
        open.writer
            .write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id: channel,
                    sequence: open.sequence,
                    log_time: time,
                    publish_time: time,
                },
                buf,
            )
            .map_err(mcap_error(path))
    }

    /// The scene: the thread as a line strip coloured by group, the bobbin as
    /// a circle (both in `bobbin`), and with a spacecraft the second blade and
    /// bobbin by symmetry and the hub (in `body`).
    fn scene(&self, s: &Sample<'_>) -> SceneUpdate {
        let stamp = Some(timestamp(s.t));
        let r = self.radius;
        let circle = |centre: Vec3| -> Vec<Point3> {
            (0..=CIRCLE_POINTS)
                .map(|k| {
                    let a = 2.0 * std::f64::consts::PI * k as f64 / CIRCLE_POINTS as f64;
                    point(&(centre + Vec3::new(r * a.sin(), 0.0, r * a.cos())))
                })
                .collect()
        };
        let line = |points: Vec<Point3>, colors: Vec<Color>, thickness: f64| LinePrimitive {
            r#type: line_primitive::Type::LineStrip as i32,
            pose: Some(Pose {
                position: Some(Vector3 {
                    x: 0.0,
                    y: 0.0,
                    z: 0.0,
                }),
                orientation: Some(identity()),
            }),
            thickness,
            scale_invariant: true,
            points,
            color: Some(color(0.3, 0.3, 0.3)),
            colors,
            indices: Vec::new(),
        };
        let entity = |frame: &str,
                      id: &str,
                      lines: Vec<LinePrimitive>,
                      cylinders: Vec<CylinderPrimitive>| SceneEntity {
            timestamp: stamp,
            frame_id: frame.to_string(),
            id: id.to_string(),
            lines,
            cylinders,
            ..Default::default()
        };
        let thread: Vec<Point3> = s.state.pos.iter().map(|p| point(&p)).collect();
        let colors: Vec<Color> = self.groups.iter().map(|&g| group_color(g)).collect();
        let mut entities = vec![
            entity(
                "bobbin",
                "thread",
                vec![line(thread, colors.clone(), 3.0)],
                vec![],
            ),
            entity(
                "bobbin",
                "bobbin",
                vec![line(circle(Vec3::zeros()), vec![], 1.5)],
                vec![],
            ),
        ];
        if let Some(hub_offset) = self.hub_offset {
            // blade 2 is blade 1 turned by π about the spin axis: (x, y, z) in
            // `bobbin` is (x + L0, y, z) in `body`, and turns to (−x − L0, −y, z)
            let mirrored: Vec<Point3> = s
                .state
                .pos
                .iter()
                .map(|p| Point3 {
                    x: -p.x - hub_offset,
                    y: -p.y,
                    z: p.z,
                })
                .collect();
            let bobbin_2 = circle(Vec3::new(-hub_offset, 0.0, 0.0));
            entities.push(entity(
                "body",
                "thread_2",
                vec![line(mirrored, colors, 3.0)],
                vec![],
            ));
            entities.push(entity(
                "body",
                "bobbin_2",
                vec![line(bobbin_2, vec![], 1.5)],
                vec![],
            ));
            let hub = CylinderPrimitive {
                pose: Some(Pose {
                    position: Some(Vector3 {
                        x: 0.0,
                        y: 0.0,
                        z: r,
                    }),
                    orientation: Some(identity()),
                }),
                size: Some(Vector3 {
                    x: hub_offset,
                    y: hub_offset,
                    z: 2.0 * r,
                }),
                bottom_scale: 1.0,
                top_scale: 1.0,
                color: Some(Color {
                    r: 0.8,
                    g: 0.7,
                    b: 0.2,
                    a: 0.6,
                }),
            };
            entities.push(entity("body", "hub", vec![], vec![hub]));
        }
        SceneUpdate {
            deletions: Vec::new(),
            entities,
        }
    }

    fn transforms(&self, s: &Sample<'_>) -> FrameTransforms {
        let stamp = Some(timestamp(s.t));
        let transform = |parent: &str, child: &str, translation: Vector3, rotation: Quaternion| {
            FrameTransform {
                timestamp: stamp,
                parent_frame_id: parent.to_string(),
                child_frame_id: child.to_string(),
                translation: Some(translation),
                rotation: Some(rotation),
            }
        };
        let zero = Vector3 {
            x: 0.0,
            y: 0.0,
            z: 0.0,
        };
        let transforms = match (self.hub_offset, s.diagnostics.spin) {
            (Some(hub_offset), Some(spin)) => {
                let half = 0.5 * spin.spin_angle;
                vec![
                    transform(
                        "world",
                        "body",
                        zero,
                        Quaternion {
                            x: 0.0,
                            y: 0.0,
                            z: half.sin(),
                            w: half.cos(),
                        },
                    ),
                    transform(
                        "body",
                        "bobbin",
                        Vector3 {
                            x: hub_offset,
                            y: 0.0,
                            z: 0.0,
                        },
                        identity(),
                    ),
                ]
            }
            _ => vec![transform("world", "bobbin", zero, identity())],
        };
        FrameTransforms { transforms }
    }
}

impl Observer for McapRecorder {
    fn start(&mut self) -> Result<(), ObserverError> {
        self.open = Some(self.create()?);
        Ok(())
    }

    fn sample(&mut self, s: &Sample<'_>) -> Result<(), ObserverError> {
        let d = s.diagnostics;
        let n = s.state.nodes();
        for c in &mut self.xyz {
            c.clear();
        }
        for (p, v) in s.state.pos.iter().zip(s.state.vel.iter()) {
            for (k, value) in [p.x, p.y, p.z, v.x, v.y, v.z].into_iter().enumerate() {
                self.xyz[k].push(value);
            }
        }
        self.groups.clear();
        // released (every node off the bobbin): no boundary node, all free
        let boundary = if s.descended == n { n } else { s.descended - 1 };
        self.groups.extend((0..n).map(|i| match i {
            i if i < boundary => 2,
            i if i == boundary => 1,
            _ => 0,
        }));
        let scene = self.scene(s);
        let transforms = self.transforms(s);
        let Some(open) = self.open.as_mut() else {
            return Err("the MCAP file was not started".into());
        };

        self.buf.clear();
        let [x, y, z, vx, vy, vz] = &self.xyz;
        proto::encode(
            &proto::THREAD_NODES,
            &[
                Value::Double(s.t),
                Value::Double(s.phi),
                Value::Uint32(s.descended as u32),
                Value::Doubles(x),
                Value::Doubles(y),
                Value::Doubles(z),
                Value::Doubles(vx),
                Value::Doubles(vy),
                Value::Doubles(vz),
                Value::Groups(&self.groups),
            ],
            &mut self.buf,
        );
        Self::write(open, &self.path, &self.buf, open.channels.nodes, s.t)?;

        self.buf.clear();
        proto::encode(
            &proto::METRICS,
            &[
                Value::Double(s.t),
                Value::Double(d.deployed_length),
                Value::Uint32(s.descended as u32),
                Value::OptionalDouble(d.delta_upsilon.map(f64::to_degrees)),
                Value::OptionalDouble(d.lag.map(f64::to_degrees)),
                Value::Double(d.boundary_tension),
                Value::Double(d.max_offline),
            ],
            &mut self.buf,
        );
        Self::write(open, &self.path, &self.buf, open.channels.metrics, s.t)?;

        if let (Some(channel), Some(spin)) = (open.channels.spacecraft, d.spin) {
            let am = spin.angular_momentum;
            self.buf.clear();
            proto::encode(
                &proto::SPACECRAFT,
                &[
                    Value::Double(s.t),
                    Value::Double(spin.spin_rate),
                    Value::Double(spin.spin_angle),
                    Value::Double(spin.torque),
                    Value::Double(am.current),
                    Value::Double(am.relative_drift()),
                    Value::Double(spin.spin_rate_eq18),
                ],
                &mut self.buf,
            );
            Self::write(open, &self.path, &self.buf, channel, s.t)?;
        }

        self.buf.clear();
        scene.encode(&mut self.buf)?;
        Self::write(open, &self.path, &self.buf, open.channels.scene, s.t)?;
        self.buf.clear();
        transforms.encode(&mut self.buf)?;
        Self::write(open, &self.path, &self.buf, open.channels.tf, s.t)?;
        Ok(())
    }

    /// Writes the metadata (the versions, the resolved scenario and how the
    /// run ended) and the summary, then syncs and renames the file.
    fn finish(&mut self, end: &RunEnd) -> Result<(), ObserverError> {
        let Some(mut open) = self.open.take() else {
            return Ok(());
        };
        let err = mcap_error(&self.path);
        let metadata = BTreeMap::from([
            ("version".to_string(), env!("CARGO_PKG_VERSION").to_string()),
            ("model_version".to_string(), MODEL_VERSION.to_string()),
            ("run_id".to_string(), self.run_id.clone()),
            ("scenario".to_string(), self.resolved.clone()),
            ("status".to_string(), end.status.name().to_string()),
            ("message".to_string(), end.message.clone()),
        ]);
        open.writer
            .write_metadata(&mcap::records::Metadata {
                name: "unspool".into(),
                metadata,
            })
            .map_err(&err)?;
        open.writer.finish().map_err(&err)?;
        open.pending.commit(open.writer.into_inner())?;
        Ok(())
    }
}
