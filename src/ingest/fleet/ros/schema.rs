//! ROS message schemas (`ros2msg`, `ros1msg`) compiled into a flat table of struct layouts that
//! the wire decoder walks.
//!
//! The `.msg` text is parsed by `re_ros_msg` (rerun's parser, already in the dependency tree
//! through the rerun SDK). What is written here is the part no crate does for both ROS 1 and
//! ROS 2: resolving the parsed types into one table (relative names, `Header`, ROS 1's built-in
//! `time` / `duration`, enum-like messages), rejecting recursive or missing types up front, and
//! each struct's smallest wire size, which bounds what a sequence length may claim.

use re_ros_msg::message_spec::{
    ArraySize, BuiltInType, ComplexType, MessageSpecification, Type, message_package,
};
use std::collections::HashMap;

/// Which serialisation the messages use.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wire {
    /// ROS 2: OMG CDR with the 4-byte encapsulation header (message encoding `cdr`).
    Cdr,
    /// ROS 1: little-endian, unaligned, u32 lengths (message encoding `ros1`).
    Ros1,
}

/// A primitive on the wire.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Prim {
    Bool,
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    I64,
    U64,
    F32,
    F64,
}

impl Prim {
    /// Bytes on the wire.
    pub fn size(self) -> usize {
        match self {
            Prim::Bool | Prim::I8 | Prim::U8 => 1,
            Prim::I16 | Prim::U16 => 2,
            Prim::I32 | Prim::U32 | Prim::F32 => 4,
            Prim::I64 | Prim::U64 | Prim::F64 => 8,
        }
    }
}

/// A field's type, resolved.
#[derive(Debug, Clone, PartialEq)]
pub enum Ty {
    P(Prim),
    Str,
    /// Elements and, for fixed-size arrays, their number.
    Array(Box<Ty>, Option<usize>),
    /// Index into [`Schema::types`].
    Struct(usize),
}

#[derive(Debug, Clone, PartialEq)]
pub struct FieldDef {
    pub name: String,
    pub ty: Ty,
}

#[derive(Debug, Clone, PartialEq)]
pub struct StructDef {
    /// `pkg/Type`.
    pub name: String,
    pub fields: Vec<FieldDef>,
    /// Smallest encoding, bytes (alignment padding not counted).
    pub min_size: usize,
}

/// A compiled message schema: the root type and every type it uses.
#[derive(Debug, Clone, PartialEq)]
pub struct Schema {
    pub types: Vec<StructDef>,
    pub root: usize,
    pub wire: Wire,
}

/// `pkg/msg/Type` and `pkg/Type` are the same type.
pub fn normalise(name: &str) -> String {
    name.trim().replace("/msg/", "/")
}

/// Largest nesting the decoder follows (real message types nest < 10 deep).
pub const MAX_DEPTH: usize = 64;

impl Schema {
    /// Compiles the schema record `name` (`pkg/msg/Type` or `pkg/Type`) with `text` (the
    /// concatenated `.msg` definitions) for `wire`.
    pub fn compile(name: &str, text: &str, wire: Wire) -> Result<Schema, String> {
        let root_name = normalise(name);
        let parsed = re_ros_msg::MessageSchema::parse(&root_name, text)
            .map_err(|e| format!("schema `{name}` does not parse: {e:#}"))?;
        let mut specs: HashMap<String, MessageSpecification> = HashMap::new();
        for mut s in std::iter::once(parsed.spec).chain(parsed.dependencies) {
            s.name = normalise(&s.name);
            if wire == Wire::Ros1 {
                // The padding byte is rosidl's (ROS 2); an empty ROS 1 message is empty.
                s.fields
                    .retain(|f| f.name != "structure_needs_at_least_one_member");
            }
            specs.entry(s.name.clone()).or_insert(s);
        }
        let mut c = Compiler {
            specs: &specs,
            wire,
            types: Vec::new(),
            index: HashMap::new(),
            visiting: Vec::new(),
        };
        let root = c.struct_of(&root_name)?;
        Ok(Schema {
            types: c.types,
            root,
            wire,
        })
    }

    /// The field `name` of struct `t`: its index and type.
    pub fn field(&self, t: usize, name: &str) -> Option<(usize, &Ty)> {
        self.types[t]
            .fields
            .iter()
            .enumerate()
            .find(|(_, f)| f.name == name)
            .map(|(i, f)| (i, &f.ty))
    }

    /// Smallest encoding of a value of `ty`, bytes.
    pub fn min_size(&self, ty: &Ty) -> usize {
        min_size(&self.types, ty)
    }
}

fn min_size(types: &[StructDef], ty: &Ty) -> usize {
    match ty {
        Ty::P(p) => p.size(),
        // The length (some CDR writers write an empty string as length 0, without the NUL).
        Ty::Str => 4,
        Ty::Array(e, Some(n)) => n.saturating_mul(min_size(types, e)),
        Ty::Array(_, None) => 4,
        Ty::Struct(i) => types[*i].min_size,
    }
}

struct Compiler<'a> {
    specs: &'a HashMap<String, MessageSpecification>,
    wire: Wire,
    types: Vec<StructDef>,
    index: HashMap<String, usize>,
    visiting: Vec<String>,
}

impl Compiler<'_> {
    fn struct_of(&mut self, name: &str) -> Result<usize, String> {
        if let Some(i) = self.index.get(name) {
            return Ok(*i);
        }
        if self.visiting.iter().any(|v| v == name) {
            return Err(format!(
                "type `{name}` contains itself ({} → {name})",
                self.visiting.join(" → ")
            ));
        }
        if self.visiting.len() >= MAX_DEPTH {
            return Err(format!("types nest more than {MAX_DEPTH} deep at `{name}`"));
        }
        let fields: Vec<FieldDef> = if let Some(b) = self.ros1_builtin(name) {
            b
        } else {
            let spec = self
                .specs
                .get(name)
                .or_else(|| builtin_interfaces(name))
                .ok_or_else(|| format!("type `{name}` is used but not defined in the schema"))?;
            self.visiting.push(name.to_string());
            let mut out = Vec::with_capacity(spec.fields.len());
            for f in &spec.fields {
                let ty = self
                    .ty(spec, &f.ty)
                    .map_err(|e| format!("{name}.{}: {e}", f.name))?;
                out.push(FieldDef {
                    name: f.name.clone(),
                    ty,
                });
            }
            self.visiting.pop();
            out
        };
        let min = fields
            .iter()
            .map(|f| min_size(&self.types, &f.ty))
            .fold(0usize, usize::saturating_add);
        let i = self.types.len();
        self.types.push(StructDef {
            name: name.to_string(),
            fields,
            min_size: min,
        });
        self.index.insert(name.to_string(), i);
        Ok(i)
    }

    /// ROS 1's built-in `time` and `duration` (two 32-bit words).
    fn ros1_builtin(&self, name: &str) -> Option<Vec<FieldDef>> {
        let (s, n) = match name {
            "time" => (Prim::U32, Prim::U32),
            "duration" => (Prim::I32, Prim::I32),
            _ => return None,
        };
        Some(vec![
            FieldDef {
                name: "secs".into(),
                ty: Ty::P(s),
            },
            FieldDef {
                name: "nsecs".into(),
                ty: Ty::P(n),
            },
        ])
    }

    fn ty(&mut self, scope: &MessageSpecification, t: &Type) -> Result<Ty, String> {
        Ok(match t {
            Type::BuiltIn(b) => builtin(b, self.wire)?,
            Type::Array { ty, size } => {
                let e = self.ty(scope, ty)?;
                let n = match size {
                    ArraySize::Fixed(n) => Some(*n),
                    ArraySize::Bounded(_) | ArraySize::Unbounded => None,
                };
                Ty::Array(Box::new(e), n)
            }
            Type::Complex(c) => {
                let name = match c {
                    ComplexType::Absolute { package, name } => format!("{package}/{name}"),
                    ComplexType::Relative { name } => match name.as_str() {
                        "time" | "duration" if self.wire == Wire::Ros1 => name.clone(),
                        "Header" => "std_msgs/Header".into(),
                        _ => match message_package(&scope.name) {
                            Some(p) => format!("{p}/{name}"),
                            None => name.clone(),
                        },
                    },
                };
                let name = normalise(&name);
                // ROS 2: constants-only messages travel as their one-byte constant type (rosidl
                // pads them); in ROS 1 they are empty.
                if self.wire == Wire::Cdr
                    && let Some(spec) = self.specs.get(&name)
                    && let Ok(Some(b)) = spec.underlying_type_if_enum_like()
                {
                    return builtin(b, self.wire);
                }
                Ty::Struct(self.struct_of(&name)?)
            }
        })
    }
}

fn builtin(b: &BuiltInType, wire: Wire) -> Result<Ty, String> {
    Ok(Ty::P(match b {
        BuiltInType::Bool => Prim::Bool,
        // ROS 1 `byte` is int8 and `char` uint8; ROS 2 maps both to an octet.
        BuiltInType::Byte if wire == Wire::Ros1 => Prim::I8,
        BuiltInType::Byte | BuiltInType::Char | BuiltInType::UInt8 => Prim::U8,
        BuiltInType::Int8 => Prim::I8,
        BuiltInType::Int16 => Prim::I16,
        BuiltInType::UInt16 => Prim::U16,
        BuiltInType::Int32 => Prim::I32,
        BuiltInType::UInt32 => Prim::U32,
        BuiltInType::Int64 => Prim::I64,
        BuiltInType::UInt64 => Prim::U64,
        BuiltInType::Float32 => Prim::F32,
        BuiltInType::Float64 => Prim::F64,
        BuiltInType::String(_) => return Ok(Ty::Str),
        BuiltInType::WString(_) => return Err("`wstring` fields are not read".into()),
    }))
}

/// `builtin_interfaces/Time` and `Duration`, which some ROS 2 writers leave out of the schema
/// text because every ROS 2 system has them.
fn builtin_interfaces(name: &str) -> Option<&'static MessageSpecification> {
    use std::sync::OnceLock;
    static TIME: OnceLock<Option<MessageSpecification>> = OnceLock::new();
    static DURATION: OnceLock<Option<MessageSpecification>> = OnceLock::new();
    let (cell, text) = match name {
        "builtin_interfaces/Time" => (&TIME, "int32 sec\nuint32 nanosec\n"),
        "builtin_interfaces/Duration" => (&DURATION, "int32 sec\nuint32 nanosec\n"),
        _ => return None,
    };
    cell.get_or_init(|| {
        re_ros_msg::MessageSchema::parse(name, text)
            .ok()
            .map(|s| s.spec)
    })
    .as_ref()
}
