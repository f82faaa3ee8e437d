//! Per-run MCAP recording for Foxglove-style replay: an observer that writes
//! every sample to `runs/<run_id>/states.mcap` (log time = `output.epoch` +
//! simulated time, in ns), one writer per run, chunks compressed as `output.mcap_compression`
//! says, no compression threads.
//!
//! Channels, each sample: `/thread/nodes` (`unspool.ThreadNodes`),
//! `/thread/scene` (`foxglove.SceneUpdate`: the thread), `/metrics`
//! (`unspool.Metrics`) and, with a spacecraft, `/spacecraft`
//! (`unspool.Spacecraft`) and `/tf` (`foxglove.FrameTransforms`: the body's
//! turn). Once, at the first sample, as nothing in them changes during a
//! run: `/bobbin/scene` (the bobbins and the hub, frame-locked) and
//! `/tf_static` (the fixed frames). A player that seeks fills each topic in
//! with its last message before the seek, so the once-sent ones stay drawn.
//! Frames: `world` (inertial, origin on the spin axis) → `body` (turned by ψ
//! about z) → `bobbin` (MODEL.md's frame, at `(L0, 0, 0)` in `body`) and
//! `bobbin_2` (the second blade's: `bobbin` turned by π about the spin
//! axis); without a spacecraft `world` → `bobbin` is the identity.
//!
//! The messages of a sample are refilled in place and encoded into one
//! buffer, so recording allocates nothing per sample once the first is written.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use foxglove::Encode;
use foxglove::messages::{
    Color, CylinderPrimitive, FrameTransform, FrameTransforms, LinePrimitive, Point3, Pose,
    Quaternion, SceneEntity, SceneUpdate, SpherePrimitive, Timestamp, Vector3, line_primitive,
};

use super::proto::{self, Value};
use super::{AtomicFile, CommitGate, OutputError, PendingRename};
use crate::math::Vec3;
use crate::run::{Observer, ObserverError, RunEnd, Sample};
use crate::scenario::{MODEL_VERSION, McapCodec, McapSettings, Scenario};

/// The error of a sample written before the file was created.
const NOT_STARTED: &str = "the MCAP file was not started";

/// Points of the drawn bobbin circle.
const CIRCLE_POINTS: usize = 48;

#[derive(Clone, Copy)]
struct Channels {
    nodes: u16,
    scene: u16,
    bobbin_scene: u16,
    /// With a spacecraft (without one, no frame moves).
    tf: Option<u16>,
    tf_static: u16,
    metrics: u16,
    spacecraft: Option<u16>,
}

/// The MCAP writer of one run (an [`Observer`]): the file is created at the
/// run's start and closed, with how the run ended, at its finish.
pub struct McapRecorder {
    path: PathBuf,
    /// Whether the file may be renamed to `path` at the finish.
    gate: CommitGate,
    run_id: String,
    resolved: String,
    settings: McapSettings,
    open: Option<OpenFile>,
    buf: Vec<u8>,
    xyz: [Vec<f64>; 6],
    groups: Vec<i32>,
    /// The thread (and with a spacecraft its mirror on the second blade),
    /// refilled each sample.
    thread: SceneUpdate,
    /// `world` → `body`, refilled each sample (with a spacecraft).
    turn: Option<FrameTransforms>,
    /// The bobbin's radius [m] and, with a spacecraft, its distance from the spin axis [m].
    radius: f64,
    hub_offset: Option<f64>,
    /// Whether the bobbins, the hub and the fixed frames have been sent.
    fixed_sent: bool,
    /// Samples seen so far (one in `settings.every` is recorded).
    samples: u64,
    /// The run's end [s]: its sample is recorded whatever its index.
    end_time: f64,
}

/// The file being written.
struct OpenFile {
    writer: mcap::Writer<BufWriter<File>>,
    pending: PendingRename,
    channels: Channels,
    sequence: u32,
    /// The log time of t = 0 [ns].
    epoch_ns: u64,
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

/// The log time [ns] of simulated time `t` [s]: `output.epoch` + t.
fn log_time(epoch_ns: u64, t: f64) -> u64 {
    epoch_ns + (t * 1e9).round().max(0.0) as u64
}

/// A log time [ns] as a Foxglove timestamp.
fn timestamp(ns: u64) -> Timestamp {
    Timestamp::new((ns / 1_000_000_000) as u32, (ns % 1_000_000_000) as u32)
}

fn point(p: &Vec3) -> Point3 {
    Point3 {
        x: p.x,
        y: p.y,
        z: p.z,
    }
}

/// `p` rounded to the nearest `f32` in each coordinate: what a drawing
/// resolves (1e-7 relative), whose zero low bits compress to nothing.
fn drawn(p: &Vec3) -> Point3 {
    Point3 {
        x: f64::from(p.x as f32),
        y: f64::from(p.y as f32),
        z: f64::from(p.z as f32),
    }
}

fn vector(x: f64, y: f64, z: f64) -> Vector3 {
    Vector3 { x, y, z }
}

fn color(r: f64, g: f64, b: f64) -> Color {
    Color { r, g, b, a: 1.0 }
}

/// The nodes off the bobbin, up to the boundary node.
const FREE_COLOR: Color = Color {
    r: 0.1,
    g: 0.4,
    b: 0.95,
    a: 1.0,
};
/// The nodes on the bobbin, from the boundary node.
const WOUND_COLOR: Color = Color {
    r: 0.55,
    g: 0.55,
    b: 0.55,
    a: 1.0,
};
/// The boundary node.
const BOUNDARY_COLOR: Color = Color {
    r: 0.9,
    g: 0.1,
    b: 0.1,
    a: 1.0,
};

fn identity() -> Quaternion {
    Quaternion {
        x: 0.0,
        y: 0.0,
        z: 0.0,
        w: 1.0,
    }
}

/// A turn by `angle` [rad] about z.
fn about_z(angle: f64) -> Quaternion {
    let half = 0.5 * angle;
    Quaternion {
        x: 0.0,
        y: 0.0,
        z: half.sin(),
        w: half.cos(),
    }
}

fn pose(position: Vector3) -> Option<Pose> {
    Some(Pose {
        position: Some(position),
        orientation: Some(identity()),
    })
}

/// A line strip through `points`, of one colour.
fn strip(points: Vec<Point3>, color: Color, thickness: f64) -> LinePrimitive {
    LinePrimitive {
        r#type: line_primitive::Type::LineStrip as i32,
        pose: pose(vector(0.0, 0.0, 0.0)),
        thickness,
        scale_invariant: true,
        points,
        color: Some(color),
        colors: Vec::new(),
        indices: Vec::new(),
    }
}

fn entity(frame: &str, id: &str) -> SceneEntity {
    SceneEntity {
        frame_id: frame.to_string(),
        id: id.to_string(),
        ..Default::default()
    }
}

fn transform(
    parent: &str,
    child: &str,
    translation: Vector3,
    rotation: Quaternion,
) -> FrameTransform {
    FrameTransform {
        timestamp: None,
        parent_frame_id: parent.to_string(),
        child_frame_id: child.to_string(),
        translation: Some(translation),
        rotation: Some(rotation),
    }
}

/// The thread's entity in `frame`: the strip of the nodes off the bobbin
/// (to the boundary node), the strip of those on it (from the boundary
/// node), and the boundary node as a sphere of diameter `r/2`.
fn thread_entity(frame: &str, id: &str, r: f64) -> SceneEntity {
    SceneEntity {
        lines: vec![
            strip(Vec::new(), FREE_COLOR, 3.0),
            strip(Vec::new(), WOUND_COLOR, 3.0),
        ],
        spheres: vec![SpherePrimitive {
            pose: pose(vector(0.0, 0.0, 0.0)),
            size: Some(vector(0.5 * r, 0.5 * r, 0.5 * r)),
            color: Some(BOUNDARY_COLOR),
        }],
        ..entity(frame, id)
    }
}

/// The bobbins and the hub, and the fixed frames, of a bobbin of radius `r`
/// [m] (at `hub_offset` [m] from the spin axis with a spacecraft), stamped `stamp`.
fn fixed_geometry(
    r: f64,
    hub_offset: Option<f64>,
    stamp: Timestamp,
) -> (SceneUpdate, FrameTransforms) {
    let circle = || -> Vec<Point3> {
        (0..=CIRCLE_POINTS)
            .map(|k| {
                let a = 2.0 * std::f64::consts::PI * k as f64 / CIRCLE_POINTS as f64;
                point(&Vec3::new(r * a.sin(), 0.0, r * a.cos()))
            })
            .collect()
    };
    let bobbin = |frame: &str, id: &str| SceneEntity {
        lines: vec![strip(circle(), color(0.3, 0.3, 0.3), 1.5)],
        ..entity(frame, id)
    };
    let mut entities = vec![bobbin("bobbin", "bobbin")];
    let transforms = match hub_offset {
        Some(hub_offset) => {
            entities.push(bobbin("bobbin_2", "bobbin_2"));
            entities.push(SceneEntity {
                cylinders: vec![CylinderPrimitive {
                    pose: pose(vector(0.0, 0.0, r)),
                    size: Some(vector(hub_offset, hub_offset, 2.0 * r)),
                    bottom_scale: 1.0,
                    top_scale: 1.0,
                    color: Some(Color {
                        r: 0.8,
                        g: 0.7,
                        b: 0.2,
                        a: 0.6,
                    }),
                }],
                ..entity("body", "hub")
            });
            // blade 2 is blade 1 turned by π about the spin axis: (x, y, z) in
            // `bobbin_2` is (−x − L0, −y, z) in `body`
            vec![
                transform("body", "bobbin", vector(hub_offset, 0.0, 0.0), identity()),
                transform(
                    "body",
                    "bobbin_2",
                    vector(-hub_offset, 0.0, 0.0),
                    about_z(std::f64::consts::PI),
                ),
            ]
        }
        None => vec![transform(
            "world",
            "bobbin",
            vector(0.0, 0.0, 0.0),
            identity(),
        )],
    };
    let stamp = Some(stamp);
    for e in &mut entities {
        e.timestamp = stamp;
        e.frame_locked = true;
    }
    let mut transforms = FrameTransforms { transforms };
    for tf in &mut transforms.transforms {
        tf.timestamp = stamp;
    }
    (
        SceneUpdate {
            deletions: Vec::new(),
            entities,
        },
        transforms,
    )
}

impl McapRecorder {
    /// The recorder of `scenario`'s run `run_id` into `path`, as `settings` say.
    pub fn new(
        path: &Path,
        scenario: &Scenario,
        settings: McapSettings,
        run_id: &str,
        gate: &CommitGate,
    ) -> McapRecorder {
        let n = scenario.model.nodes();
        let r = scenario.model.winding.outer_radius;
        let hub_offset = scenario.model.spacecraft.as_ref().map(|s| s.hub_offset);
        let mut entities = vec![thread_entity("bobbin", "thread", r)];
        if hub_offset.is_some() {
            entities.push(thread_entity("bobbin_2", "thread_2", r));
        }
        McapRecorder {
            gate: gate.clone(),
            path: path.to_path_buf(),
            run_id: run_id.to_string(),
            resolved: scenario.resolved_toml(),
            settings,
            open: None,
            buf: Vec::new(),
            xyz: std::array::from_fn(|_| Vec::with_capacity(n)),
            groups: Vec::with_capacity(n),
            thread: SceneUpdate {
                deletions: Vec::new(),
                entities,
            },
            turn: hub_offset.map(|_| FrameTransforms {
                transforms: vec![transform(
                    "world",
                    "body",
                    vector(0.0, 0.0, 0.0),
                    identity(),
                )],
            }),
            radius: r,
            hub_offset,
            fixed_sent: false,
            samples: 0,
            end_time: scenario.plan.end_time,
        }
    }

    /// Creates the file (under a temporary name) with its schemas and channels.
    fn create(&self) -> Result<OpenFile, OutputError> {
        let path = &self.path;
        let (file, pending) = AtomicFile::create(path)?.gated(&self.gate).into_parts();
        let err = mcap_error(path);
        let (compression, level) = match self.settings.codec {
            McapCodec::Zstd => (Some(mcap::Compression::Zstd), self.settings.zstd_level),
            McapCodec::Lz4 => (Some(mcap::Compression::Lz4), 0),
            McapCodec::None => (None, 0),
        };
        let mut writer = mcap::WriteOptions::new()
            .compression(compression)
            .compression_level(level)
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
        let spacecraft = match self.turn {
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
        let bobbin_scene = foxglove(SceneUpdate::get_schema(), "/bobbin/scene")?;
        let tf = match self.turn {
            Some(_) => Some(foxglove(FrameTransforms::get_schema(), "/tf")?),
            None => None,
        };
        let tf_static = foxglove(FrameTransforms::get_schema(), "/tf_static")?;
        Ok(OpenFile {
            writer,
            pending,
            channels: Channels {
                nodes,
                scene,
                bobbin_scene,
                tf,
                tf_static,
                metrics,
                spacecraft,
            },
            sequence: 0,
            epoch_ns: self.settings.epoch_ns,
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
        let time = log_time(open.epoch_ns, t);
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

    /// Encodes `message` into the buffer and writes it on `channel` at `t` [s].
    fn send<M>(&mut self, message: &M, channel: u16, t: f64) -> Result<(), ObserverError>
    where
        M: Encode,
        M::Error: std::error::Error + Send + Sync + 'static,
    {
        let open = self.open.as_mut().ok_or(NOT_STARTED)?;
        self.buf.clear();
        message.encode(&mut self.buf)?;
        Self::write(open, &self.path, &self.buf, channel, t)?;
        Ok(())
    }

    /// Refills the thread's scene with the nodes of sample `s`, the first
    /// `boundary` off the bobbin (`boundary = n`: every node off, no boundary node).
    fn refill_thread(&mut self, s: &Sample<'_>, boundary: usize) {
        let stamp = Some(timestamp(log_time(self.settings.epoch_ns, s.t)));
        let (first, mirrors) = self
            .thread
            .entities
            .split_first_mut()
            .expect("the scene has the thread");
        first.timestamp = stamp;
        let [off, on] = &mut first.lines[..] else {
            unreachable!("the thread is drawn as two strips")
        };
        off.points.clear();
        on.points.clear();
        for (i, p) in s.state.pos.iter().enumerate() {
            if i <= boundary {
                off.points.push(drawn(&p));
            }
            if i >= boundary {
                on.points.push(drawn(&p));
            }
        }
        match on.points.first() {
            Some(&at) => {
                if let Some(pose) = first.spheres.first_mut().and_then(|s| s.pose.as_mut()) {
                    pose.position = Some(vector(at.x, at.y, at.z));
                }
            }
            None => first.spheres.clear(),
        }
        // the second blade: the same points, in its own frame
        for mirror in mirrors {
            mirror.timestamp = stamp;
            for (line, of) in mirror.lines.iter_mut().zip(&first.lines) {
                line.points.clone_from(&of.points);
            }
            mirror.spheres.clone_from(&first.spheres);
        }
    }
}

impl Observer for McapRecorder {
    fn start(&mut self) -> Result<(), ObserverError> {
        self.open = Some(self.create()?);
        Ok(())
    }

    fn sample(&mut self, s: &Sample<'_>) -> Result<(), ObserverError> {
        let index = self.samples;
        self.samples += 1;
        if !index.is_multiple_of(self.settings.every) && s.t < self.end_time {
            return Ok(());
        }
        let d = s.diagnostics;
        let n = s.state.nodes();
        let channels = self.open.as_ref().ok_or(NOT_STARTED)?.channels;
        if !std::mem::replace(&mut self.fixed_sent, true) {
            let stamp = timestamp(log_time(self.settings.epoch_ns, s.t));
            let (scene, transforms) = fixed_geometry(self.radius, self.hub_offset, stamp);
            self.send(&scene, channels.bobbin_scene, s.t)?;
            self.send(&transforms, channels.tf_static, s.t)?;
        }
        for c in &mut self.xyz {
            c.clear();
        }
        for (p, v) in s.state.pos.iter().zip(s.state.vel.iter()) {
            for (k, value) in [p.x, p.y, p.z, v.x, v.y, v.z].into_iter().enumerate() {
                self.xyz[k].push(value);
            }
        }
        self.groups.clear();
        let boundary = super::boundary_node(n, s.descended);
        self.groups
            .extend((0..n).map(|i| super::node_group(i, boundary)));
        let open = self.open.as_mut().ok_or(NOT_STARTED)?;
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

        self.refill_thread(s, boundary);
        let thread = std::mem::take(&mut self.thread);
        let sent = self.send(&thread, channels.scene, s.t);
        self.thread = thread;
        sent?;
        if let (Some(mut turn), Some(spin), Some(channel)) = (self.turn.take(), d.spin, channels.tf)
        {
            let tf = &mut turn.transforms[0];
            tf.timestamp = Some(timestamp(log_time(self.settings.epoch_ns, s.t)));
            tf.rotation = Some(about_z(spin.spin_angle));
            let sent = self.send(&turn, channel, s.t);
            self.turn = Some(turn);
            sent?;
        }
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
