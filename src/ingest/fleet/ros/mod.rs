//! ROS logs in MCAP: ROS 2 (`cdr` messages, `ros2msg` schemas) and ROS 1 (`ros1`, `ros1msg`),
//! decoded from the schema text each file carries; the standard ego and object types are
//! recognised by name ([`layout::builtin`]), others through the mapping file.

pub mod idl;
pub mod layout;
pub mod schema;
pub mod wire;
pub mod write;

use layout::{Compiled, Layout, Role};
use schema::{Schema, Wire};

use super::super::mcap_file::MessageRef;

/// A layout given in the mapping file for a message type that is not built in.
#[derive(Debug, Clone, PartialEq, serde::Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum MappedLayout {
    Ego(layout::EgoLayout),
    Accel(layout::AccelLayout),
    Objects(layout::ObjectsLayout),
}

impl MappedLayout {
    fn layout(&self) -> Layout {
        match self {
            MappedLayout::Ego(l) => Layout::Ego(l.clone()),
            MappedLayout::Accel(l) => Layout::Accel(l.clone()),
            MappedLayout::Objects(l) => Layout::Objects(l.clone()),
        }
    }
}

/// The message encodings read here.
pub fn is_ros(message_encoding: &str) -> bool {
    matches!(message_encoding, "cdr" | "ros1")
}

/// One ROS channel that carries a car-following role.
#[derive(Debug)]
pub struct RosChannel {
    pub role: Role,
    pub type_name: String,
    pub schema: Schema,
    pub compiled: Compiled,
    /// The fields `compiled` reads: the decoder skips the others.
    pub need: wire::Need,
    /// Values the last message decoded into (the next one's allocation). A `Cell`: a channel
    /// is read by one thread.
    last_len: std::cell::Cell<usize>,
}

impl RosChannel {
    /// Decodes and extracts one message.
    pub fn read(&self, data: &[u8]) -> Result<layout::Extracted, String> {
        let d = wire::decode_need(&self.schema, data, &self.need, self.last_len.get())?;
        self.last_len.set(d.vals.len());
        self.compiled.extract(&d)
    }
}

/// The channel of message `m` if its type has a layout (built in, or in `mapped` by type
/// name); `Ok(None)` when the type plays no role; an error when the type has a layout but its
/// schema cannot be read or lacks the layout's fields.
pub fn channel_for(
    m: &MessageRef,
    mapped: &std::collections::BTreeMap<String, MappedLayout>,
) -> Result<Option<RosChannel>, String> {
    let wire = match m.channel.message_encoding.as_str() {
        "cdr" => Wire::Cdr,
        "ros1" => Wire::Ros1,
        _ => return Ok(None),
    };
    let Some(s) = m.schema else {
        return Err(format!(
            "`{}` channel without a schema",
            m.channel.message_encoding
        ));
    };
    let type_name = s.name.clone();
    let norm = schema::normalise(&type_name);
    let layout = mapped
        .iter()
        .find(|(k, _)| schema::normalise(k) == norm)
        .map(|(_, l)| l.layout())
        .or_else(|| layout::builtin(&type_name));
    let Some(layout) = layout else {
        return Ok(None);
    };
    let text = std::str::from_utf8(&s.data)
        .map_err(|_| format!("`{type_name}`: schema text is not UTF-8"))?;
    let schema = match (wire, s.encoding.as_str()) {
        (Wire::Cdr, "ros2msg") | (Wire::Ros1, "ros1msg") => {
            Schema::compile(&type_name, text, wire)?
        }
        (Wire::Cdr, "ros2idl") => idl::compile(&type_name, text)?,
        (_, other) => {
            return Err(format!(
                "`{type_name}`: schema encoding `{other}` with message encoding `{}` (expected {})",
                m.channel.message_encoding,
                if wire == Wire::Cdr {
                    "`ros2msg` or `ros2idl`"
                } else {
                    "`ros1msg`"
                }
            ));
        }
    };
    let compiled = Compiled::new(&layout, &schema)
        .map_err(|e| format!("`{type_name}` as {}: {e}", layout.role().name()))?;
    let need = compiled.need(&schema);
    Ok(Some(RosChannel {
        role: layout.role(),
        type_name,
        schema,
        compiled,
        need,
        last_len: std::cell::Cell::new(0),
    }))
}
