//! The protobuf messages of unspool's own MCAP channels. Each message is
//! declared once, with fixed field numbers; the wire encoding, the MCAP
//! schema (a `FileDescriptorSet`) and `schemas/unspool.proto` all come from
//! these declarations, so they cannot disagree. Field numbers are never
//! reused or renumbered: new fields get new numbers.

use prost::encoding;
use prost_types::field_descriptor_proto::{Label, Type};
use prost_types::{
    DescriptorProto, EnumDescriptorProto, EnumValueDescriptorProto, FieldDescriptorProto,
    FileDescriptorProto, FileDescriptorSet, OneofDescriptorProto,
};

/// The protobuf package.
pub const PACKAGE: &str = "unspool";

/// A field's type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    Double,
    Uint32,
    /// The [`NODE_GROUP`] enum.
    NodeGroup,
}

/// How many values a field holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Arity {
    /// Exactly one (proto3 implicit presence).
    One,
    /// Zero or one (proto3 `optional`): absent where the quantity does not apply.
    Optional,
    /// Any number (packed).
    Repeated,
}

/// One field of a message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Field {
    pub name: &'static str,
    pub number: u32,
    pub kind: Kind,
    pub arity: Arity,
    /// Meaning and unit.
    pub doc: &'static str,
}

/// One message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Message {
    pub name: &'static str,
    pub doc: &'static str,
    pub fields: &'static [Field],
}

impl Message {
    /// The MCAP schema name, `unspool.<Name>`.
    pub fn full_name(&self) -> String {
        format!("{PACKAGE}.{}", self.name)
    }
}

const fn field(
    name: &'static str,
    number: u32,
    kind: Kind,
    arity: Arity,
    doc: &'static str,
) -> Field {
    Field {
        name,
        number,
        kind,
        arity,
        doc,
    }
}

use Arity::{One, Optional, Repeated};
use Kind::{Double, NodeGroup, Uint32};

/// The node groups of MODEL.md §4, values of the `NodeGroup` enum.
pub const NODE_GROUP: &[(&str, i32, &str)] = &[
    ("BOBBIN", 0, "on the bobbin, moving with it"),
    (
        "BOUNDARY",
        1,
        "the boundary node, linked to the tangent point Q",
    ),
    ("FREE", 2, "descended, moving freely"),
];

/// `/thread/nodes`: the full state of every node.
pub const THREAD_NODES: Message = Message {
    name: "ThreadNodes",
    doc: "The state of every node at one sample, in the bobbin frame of MODEL.md (node 1, the tip, first).",
    fields: &[
        field("t", 1, Double, One, "simulated time [s]"),
        field("phi", 2, Double, One, "bobbin angle phi [rad]"),
        field(
            "descended",
            3,
            Uint32,
            One,
            "number of nodes off the bobbin D",
        ),
        field("x", 4, Double, Repeated, "node positions x [m]"),
        field("y", 5, Double, Repeated, "node positions y [m]"),
        field("z", 6, Double, Repeated, "node positions z [m]"),
        field(
            "vx",
            7,
            Double,
            Repeated,
            "node velocities relative to the bobbin frame x [m/s]",
        ),
        field("vy", 8, Double, Repeated, "node velocities y [m/s]"),
        field("vz", 9, Double, Repeated, "node velocities z [m/s]"),
        field("group", 10, NodeGroup, Repeated, "group of each node"),
    ],
};

/// `/spacecraft`: the body's spin and the angular-momentum account.
pub const SPACECRAFT: Message = Message {
    name: "Spacecraft",
    doc: "The spinning body at one sample.",
    fields: &[
        field("t", 1, Double, One, "simulated time [s]"),
        field("spin_rate", 2, Double, One, "body spin rate Omega [rad/s]"),
        field("spin_angle", 3, Double, One, "body spin angle psi [rad]"),
        field(
            "torque",
            4,
            Double,
            One,
            "torque of the blades on the body (15) [N*m]",
        ),
        field(
            "angmom",
            5,
            Double,
            One,
            "angular momentum H about the spin axis, inertial [kg*m^2/s]",
        ),
        field(
            "angmom_drift",
            6,
            Double,
            One,
            "(H - H(0) - sum of event jumps) / |H(0)|",
        ),
        field(
            "spin_rate_eq18",
            7,
            Double,
            One,
            "Omega_18 of MODEL.md (18) at the deployed length [rad/s]",
        ),
    ],
};

/// `/metrics`: the thread's reported quantities.
pub const METRICS: Message = Message {
    name: "Metrics",
    doc: "What a run reports at one sample (MODEL.md section 9).",
    fields: &[
        field("t", 1, Double, One, "simulated time [s]"),
        field("deployed_length", 2, Double, One, "r*phi [m]"),
        field(
            "descended",
            3,
            Uint32,
            One,
            "number of nodes off the bobbin D",
        ),
        field(
            "dv_deg",
            4,
            Double,
            Optional,
            "angle dv (19) of the chosen node [deg]; absent while it is on the bobbin",
        ),
        field(
            "lag_deg",
            5,
            Double,
            Optional,
            "signed in-plane lag of the chosen node [deg]; absent while it is on the bobbin",
        ),
        field(
            "boundary_tension",
            6,
            Double,
            One,
            "axial force of the boundary link, positive in tension [N]",
        ),
        field(
            "max_offline",
            7,
            Double,
            One,
            "largest distance of a descended node from y = 0, z = r [m]",
        ),
    ],
};

/// Every message of the package.
pub const MESSAGES: &[Message] = &[THREAD_NODES, SPACECRAFT, METRICS];

/// A field's value, in the order of the message's fields.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Value<'a> {
    Double(f64),
    OptionalDouble(Option<f64>),
    Uint32(u32),
    Doubles(&'a [f64]),
    Groups(&'a [i32]),
}

/// Encodes `values` (one per field, in order) as `message`.
///
/// # Panics
/// If a value does not match its field's kind and arity: a programming error
/// of the caller, caught by the tests of every message.
pub fn encode(message: &Message, values: &[Value<'_>], buf: &mut Vec<u8>) {
    assert_eq!(
        values.len(),
        message.fields.len(),
        "{}: one value per field",
        message.name
    );
    for (f, v) in message.fields.iter().zip(values) {
        let tag = f.number;
        match (f.kind, f.arity, *v) {
            (Double, One, Value::Double(x)) => {
                if x != 0.0 {
                    encoding::double::encode(tag, &x, buf);
                }
            }
            (Double, Optional, Value::OptionalDouble(x)) => {
                if let Some(x) = x {
                    encoding::double::encode(tag, &x, buf);
                }
            }
            (Uint32, One, Value::Uint32(x)) => {
                if x != 0 {
                    encoding::uint32::encode(tag, &x, buf);
                }
            }
            (Double, Repeated, Value::Doubles(xs)) => {
                if !xs.is_empty() {
                    encoding::double::encode_packed(tag, xs, buf);
                }
            }
            (NodeGroup, Repeated, Value::Groups(gs)) => {
                if !gs.is_empty() {
                    encoding::int32::encode_packed(tag, gs, buf);
                }
            }
            (kind, arity, value) => {
                panic!(
                    "{}.{}: a {kind:?} {arity:?} field given {value:?}",
                    message.name, f.name
                )
            }
        }
    }
}

/// A field's JSON name as protoc writes it into descriptors: each `_`
/// dropped and the letter after it capitalised (`spin_rate_eq18` → `spinRateEq18`).
fn json_name(name: &str) -> String {
    let mut out = String::with_capacity(name.len());
    let mut upper = false;
    for c in name.chars() {
        match c {
            '_' => upper = true,
            c if upper => {
                out.extend(c.to_uppercase());
                upper = false;
            }
            c => out.push(c),
        }
    }
    out
}

fn field_descriptor(f: &Field, oneof_index: Option<i32>) -> FieldDescriptorProto {
    let (r#type, type_name) = match f.kind {
        Double => (Type::Double, None),
        Uint32 => (Type::Uint32, None),
        NodeGroup => (Type::Enum, Some(format!(".{PACKAGE}.NodeGroup"))),
    };
    FieldDescriptorProto {
        name: Some(f.name.to_string()),
        number: Some(f.number as i32),
        label: Some(if f.arity == Repeated {
            Label::Repeated
        } else {
            Label::Optional
        } as i32),
        r#type: Some(r#type as i32),
        type_name,
        json_name: Some(json_name(f.name)),
        oneof_index,
        proto3_optional: (f.arity == Optional).then_some(true),
        ..Default::default()
    }
}

fn message_descriptor(m: &Message) -> DescriptorProto {
    let mut oneofs = Vec::new();
    let field = m
        .fields
        .iter()
        .map(|f| {
            let index = (f.arity == Optional).then(|| {
                oneofs.push(OneofDescriptorProto {
                    name: Some(format!("_{}", f.name)),
                    options: None,
                });
                oneofs.len() as i32 - 1
            });
            field_descriptor(f, index)
        })
        .collect();
    DescriptorProto {
        name: Some(m.name.to_string()),
        field,
        oneof_decl: oneofs,
        ..Default::default()
    }
}

/// The `FileDescriptorSet` of `unspool.proto`, as MCAP protobuf schemas carry it.
pub fn file_descriptor_set() -> Vec<u8> {
    use prost::Message as _;
    let file = FileDescriptorProto {
        name: Some(format!("{PACKAGE}.proto")),
        package: Some(PACKAGE.to_string()),
        syntax: Some("proto3".to_string()),
        message_type: MESSAGES.iter().map(message_descriptor).collect(),
        enum_type: vec![EnumDescriptorProto {
            name: Some("NodeGroup".to_string()),
            value: NODE_GROUP
                .iter()
                .map(|&(name, number, _)| EnumValueDescriptorProto {
                    name: Some(name.to_string()),
                    number: Some(number),
                    options: None,
                })
                .collect(),
            ..Default::default()
        }],
        ..Default::default()
    };
    FileDescriptorSet { file: vec![file] }.encode_to_vec()
}

/// The text of `schemas/unspool.proto`.
pub fn proto_text() -> String {
    let mut out = format!(
        "// The messages of unspool's MCAP channels. Generated from src/output/proto.rs\n\
         // (a test fails if this file differs). Field numbers are fixed: they are never\n\
         // reused or renumbered.\nsyntax = \"proto3\";\n\npackage {PACKAGE};\n\n// The node groups of MODEL.md section 4.\nenum NodeGroup {{\n"
    );
    for (name, number, doc) in NODE_GROUP {
        out.push_str(&format!("  {name} = {number};  // {doc}\n"));
    }
    out.push_str("}\n");
    for m in MESSAGES {
        out.push_str(&format!("\n// {}\nmessage {} {{\n", m.doc, m.name));
        for f in m.fields {
            let arity = match f.arity {
                One => "",
                Optional => "optional ",
                Repeated => "repeated ",
            };
            let kind = match f.kind {
                Double => "double",
                Uint32 => "uint32",
                NodeGroup => "NodeGroup",
            };
            out.push_str(&format!(
                "  {arity}{kind} {} = {};  // {}\n",
                f.name, f.number, f.doc
            ));
        }
        out.push_str("}\n");
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn json_names_are_protocs() {
        // as protoc 3+ writes them (descriptor.cc ToJsonName)
        assert_eq!(json_name("spin_rate_eq18"), "spinRateEq18");
        assert_eq!(json_name("t"), "t");
        assert_eq!(json_name("angmom_drift"), "angmomDrift");
        assert_eq!(json_name("dv_deg"), "dvDeg");
    }

    #[test]
    fn field_numbers_are_unique_and_positive() {
        for m in MESSAGES {
            let mut numbers: Vec<u32> = m.fields.iter().map(|f| f.number).collect();
            numbers.sort();
            numbers.dedup();
            assert_eq!(numbers.len(), m.fields.len(), "{}", m.name);
            assert!(numbers[0] >= 1);
        }
    }

    #[test]
    fn thread_nodes_encode_as_protobuf_wire_format() {
        let mut buf = Vec::new();
        encode(
            &THREAD_NODES,
            &[
                Value::Double(1.5),
                Value::Double(0.0),
                Value::Uint32(2),
                Value::Doubles(&[1.0, 2.0]),
                Value::Doubles(&[]),
                Value::Doubles(&[]),
                Value::Doubles(&[]),
                Value::Doubles(&[]),
                Value::Doubles(&[]),
                Value::Groups(&[1, 0]),
            ],
            &mut buf,
        );
        // t: tag 1 fixed64; descended: tag 3 varint; x: tag 4 packed (16 bytes); group: tag 10 packed
        let mut expected = vec![0x09];
        expected.extend(1.5f64.to_le_bytes());
        expected.extend([0x18, 2, 0x22, 16]);
        expected.extend(1.0f64.to_le_bytes());
        expected.extend(2.0f64.to_le_bytes());
        expected.extend([0x52, 2, 1, 0]);
        assert_eq!(buf, expected);
    }
}
