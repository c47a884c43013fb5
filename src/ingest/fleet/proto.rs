//! Decoding only the fields the pair stage reads from a protobuf message, through a [`Plan`]
//! resolved once per channel from the channel's descriptor.
//!
//! Hand-written because the crates at hand decode whole messages: prost-reflect's
//! `DynamicMessage` builds a map of owned values per message (a `String` per string, a `Vec`
//! and a message per tracked object), which held the fleet read to ~21 MB/s; prost's wire
//! helpers (`prost::encoding`) are `doc(hidden)`, not a public API. Here the plan maps field
//! numbers to the slots of cf-scan's fields (`FieldMap` paths, nested messages included); a
//! message is one walk over its keys that converts the wanted scalars into [`PVal`]s, steps
//! over every other field by its wire type (a length-delimited field is one bounds check), and
//! writes tracked objects into a buffer reused from message to message, so that a message
//! allocates nothing once the buffer has grown to the largest object list.
//!
//! The values are prost-reflect's: a field of the schema that the message does not set has its
//! default (proto3 zero, proto2 `[default = ...]`), a field that occurs twice keeps the last
//! value, a nested message that occurs twice is merged, a path that is not in the schema or
//! does not end at a singular scalar reads as absent, a member of a oneof is cleared by a later
//! sibling, and a wanted field with a wire type that is not its kind's is an error. Framing is
//! checked everywhere it is walked (every key, every length against the bytes left); the
//! insides of skipped length-delimited fields are not (DynamicMessage rejected a message whose
//! unread parts were corrupt; this reads it). Where the two differ on purpose: more than
//! [`MAX_OBJECTS`] objects or a message over 4 GiB is an error here; and a map field with a
//! wire type other than length-delimited is skipped by its wire type here, while prost-reflect
//! reads a map entry regardless and so parses the bytes after it differently.
//! `tests` and the `fleet` fuzz target check the two agree wherever DynamicMessage decodes.

use prost_reflect::{FieldDescriptor, Kind, MessageDescriptor, Value};

/// A scalar of a message, as prost-reflect's [`Value`] of the field's kind would hold it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum PVal {
    /// The path is not in the schema, or does not end at a singular scalar.
    Absent,
    F64(f64),
    F32(f32),
    I64(i64),
    I32(i32),
    U64(u64),
    U32(u32),
    Bool(bool),
    Enum(i32),
    /// A string: bytes `start..end` of the message (checked to be UTF-8).
    Str(u32, u32),
    /// A string default of the schema: index into [`Plan::strings`].
    DefaultStr(u16),
    Bytes,
}

impl PVal {
    /// As `decode::pv_f64`: numbers, not booleans or enums.
    pub(super) fn f64(self) -> Option<f64> {
        match self {
            PVal::F64(x) => Some(x),
            PVal::F32(x) => Some(x as f64),
            PVal::I64(x) => Some(x as f64),
            PVal::I32(x) => Some(x as f64),
            PVal::U64(x) => Some(x as f64),
            PVal::U32(x) => Some(x as f64),
            _ => None,
        }
    }
    /// Integers and enum numbers, not floats.
    pub(super) fn i64(self) -> Option<i64> {
        match self {
            PVal::I64(x) => Some(x),
            PVal::I32(x) => Some(x as i64),
            PVal::U32(x) => Some(x as i64),
            PVal::U64(x) => i64::try_from(x).ok(),
            PVal::Enum(x) => Some(x as i64),
            _ => None,
        }
    }
    pub(super) fn bool(self) -> Option<bool> {
        match self {
            PVal::Bool(b) => Some(b),
            _ => None,
        }
    }
    /// A string, or a number written out.
    pub(super) fn string(self, data: &[u8], plan: &Plan) -> Option<String> {
        match self {
            PVal::Str(s, e) => std::str::from_utf8(data.get(s as usize..e as usize)?)
                .ok()
                .map(str::to_owned),
            PVal::DefaultStr(i) => plan.strings.get(i as usize).cloned(),
            other => other.f64().map(|x| x.to_string()),
        }
    }
}

/// How a scalar is encoded on the wire.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Leaf {
    Double,
    Float,
    Int32,
    Int64,
    Uint32,
    Uint64,
    Sint32,
    Sint64,
    Fixed32,
    Fixed64,
    Sfixed32,
    Sfixed64,
    Bool,
    Enum,
    String,
    Bytes,
}

impl Leaf {
    fn of(kind: &Kind) -> Option<Leaf> {
        Some(match kind {
            Kind::Double => Leaf::Double,
            Kind::Float => Leaf::Float,
            Kind::Int32 => Leaf::Int32,
            Kind::Int64 => Leaf::Int64,
            Kind::Uint32 => Leaf::Uint32,
            Kind::Uint64 => Leaf::Uint64,
            Kind::Sint32 => Leaf::Sint32,
            Kind::Sint64 => Leaf::Sint64,
            Kind::Fixed32 => Leaf::Fixed32,
            Kind::Fixed64 => Leaf::Fixed64,
            Kind::Sfixed32 => Leaf::Sfixed32,
            Kind::Sfixed64 => Leaf::Sfixed64,
            Kind::Bool => Leaf::Bool,
            Kind::Enum(_) => Leaf::Enum,
            Kind::String => Leaf::String,
            Kind::Bytes => Leaf::Bytes,
            Kind::Message(_) => return None,
        })
    }
    fn wire(self) -> u8 {
        match self {
            Leaf::Double | Leaf::Fixed64 | Leaf::Sfixed64 => I64,
            Leaf::Float | Leaf::Fixed32 | Leaf::Sfixed32 => I32,
            Leaf::String | Leaf::Bytes => LEN,
            _ => VARINT,
        }
    }
}

const VARINT: u8 = 0;
const I64: u8 = 1;
const LEN: u8 = 2;
const SGROUP: u8 = 3;
const EGROUP: u8 = 4;
const I32: u8 = 5;
/// Nesting of skipped groups allowed (prost's recursion limit).
const MAX_GROUP_DEPTH: usize = 100;
/// Objects one message may list. An empty object takes 2 bytes on the wire and about 200 in
/// memory, so without a bound a hostile 256 MiB chunk would ask for tens of GB; no perception
/// stack tracks this many objects around one vehicle.
pub(super) const MAX_OBJECTS: usize = 65_536;

/// What to do with one field number of a message.
#[derive(Debug, Clone)]
enum Act {
    /// A scalar that fills these slots.
    Leaf(Vec<u8>, Leaf),
    /// A singular message (a group when the flag is set) holding wanted fields.
    Nested(Node, bool),
    /// The repeated message of tracked objects: each occurrence is one object.
    List(Node, bool),
}

/// The wanted fields of one message type, by field number.
#[derive(Debug, Clone, Default)]
struct Node {
    fields: Vec<(u32, Act)>,
    /// (seen, wanted): a field of a oneof clears the oneof's other members, so seeing `seen`
    /// resets the wanted member `wanted` to its default (as DynamicMessage does).
    resets: Vec<(u32, u32)>,
}

impl Node {
    fn get(&self, number: u32) -> Option<&Act> {
        self.fields
            .iter()
            .find_map(|(n, a)| (*n == number).then_some(a))
    }
    /// Notes the oneof siblings of wanted field `f` of this node's message.
    fn note_oneof(&mut self, f: &FieldDescriptor) {
        let Some(o) = f.containing_oneof() else {
            return;
        };
        for g in o.fields() {
            let r = (g.number(), f.number());
            if g.number() != f.number() && !self.resets.contains(&r) {
                self.resets.push(r);
            }
        }
    }
    fn entry(&mut self, number: u32, make: impl FnOnce() -> Act) -> &mut Act {
        let i = match self.fields.iter().position(|(n, _)| *n == number) {
            Some(i) => i,
            None => {
                self.fields.push((number, make()));
                self.fields.len() - 1
            }
        };
        &mut self.fields[i].1
    }
}

/// The fields of one channel's message type that cf-scan reads, resolved through its
/// descriptor: scalar slots of the message, and optionally one repeated message of objects
/// with scalar slots of its own.
#[derive(Debug, Clone)]
pub(super) struct Plan {
    root: Node,
    /// Each slot's value when the message does not set it.
    top_defaults: Vec<PVal>,
    obj_defaults: Vec<PVal>,
    strings: Vec<String>,
    name: String,
}

/// The resolution of one dotted path: the fields from the root, with their descriptors.
fn resolve(desc: &MessageDescriptor, path: &str) -> Option<Vec<FieldDescriptor>> {
    let mut cur = desc.clone();
    let mut out = Vec::new();
    let mut parts = path.split('.').peekable();
    while let Some(p) = parts.next() {
        let f = cur.get_field_by_name(p)?;
        if parts.peek().is_some() {
            // Into a singular message only: a list or map in the middle reads as absent.
            match f.kind() {
                Kind::Message(m) if !f.is_list() && !f.is_map() => cur = m,
                _ => return None,
            }
        }
        out.push(f);
    }
    Some(out)
}

impl Plan {
    /// A plan that reads `scalars` (dotted paths, by slot) of `desc`, and, with `list`, the
    /// repeated message at a path and the scalar paths of its elements (by object slot).
    pub(super) fn new(
        desc: &MessageDescriptor,
        scalars: &[&str],
        list: Option<(&str, &[&str])>,
    ) -> Plan {
        let mut plan = Plan {
            root: Node::default(),
            top_defaults: vec![PVal::Absent; scalars.len()],
            obj_defaults: vec![PVal::Absent; list.map_or(0, |l| l.1.len())],
            strings: Vec::new(),
            name: desc.full_name().to_string(),
        };
        for (slot, path) in scalars.iter().enumerate() {
            if let Some(fs) = resolve(desc, path)
                && let Some(d) = plan.leaf_default(fs.last().expect("a path has a field"))
            {
                plan.top_defaults[slot] = d;
                insert(&mut plan.root, &fs, slot as u8);
            }
        }
        let Some((path, fields)) = list else {
            return plan;
        };
        let Some(fs) = resolve(desc, path) else {
            return plan;
        };
        let last = fs.last().expect("a path has a field");
        let Kind::Message(elem) = last.kind() else {
            return plan;
        };
        if !last.is_list() {
            return plan;
        }
        let mut inner = Node::default();
        for (slot, p) in fields.iter().enumerate() {
            if let Some(f) = resolve(&elem, p)
                && let Some(d) = plan.leaf_default(f.last().expect("a path has a field"))
            {
                plan.obj_defaults[slot] = d;
                insert(&mut inner, &f, slot as u8);
            }
        }
        // The nodes down to the list, then the list itself.
        let mut node = &mut plan.root;
        for f in &fs[..fs.len() - 1] {
            node.note_oneof(f);
            node = match node.entry(f.number(), || Act::Nested(Node::default(), f.is_group())) {
                Act::Nested(n, _) => n,
                _ => return plan,
            };
        }
        node.note_oneof(last);
        node.fields
            .push((last.number(), Act::List(inner, last.is_group())));
        plan
    }

    /// The default of a field that ends a scalar path (`None`: the path reads as absent).
    fn leaf_default(&mut self, f: &FieldDescriptor) -> Option<PVal> {
        if f.is_list() || f.is_map() {
            return None;
        }
        Leaf::of(&f.kind())?;
        Some(match f.default_value() {
            Value::F64(x) => PVal::F64(x),
            Value::F32(x) => PVal::F32(x),
            Value::I64(x) => PVal::I64(x),
            Value::I32(x) => PVal::I32(x),
            Value::U64(x) => PVal::U64(x),
            Value::U32(x) => PVal::U32(x),
            Value::Bool(b) => PVal::Bool(b),
            Value::EnumNumber(x) => PVal::Enum(x),
            Value::String(s) => {
                self.strings.push(s);
                PVal::DefaultStr((self.strings.len() - 1) as u16)
            }
            _ => PVal::Bytes,
        })
    }

    /// Decodes `data` into `out` (its slots reset to the defaults, its objects emptied).
    pub(super) fn decode(&self, data: &[u8], out: &mut Projected) -> Result<(), String> {
        if data.len() > u32::MAX as usize {
            return Err("message over 4 GiB".into());
        }
        out.top.clear();
        out.top.extend_from_slice(&self.top_defaults);
        out.n_objects = 0;
        let mut w = Walk {
            data,
            pos: 0,
            plan: self,
            out,
        };
        w.message(&self.root, data.len(), None, None)
            .map_err(|why| format!("does not decode as {}: {why}", self.name))
    }
}

/// Adds the path `fs` (ending at a scalar) to `node`, filling `slot`.
fn insert(node: &mut Node, fs: &[FieldDescriptor], slot: u8) {
    let (last, init) = fs.split_last().expect("a path has a field");
    let mut node = node;
    for f in init {
        node.note_oneof(f);
        node = match node.entry(f.number(), || Act::Nested(Node::default(), f.is_group())) {
            Act::Nested(n, _) => n,
            // A field number is one kind in one schema: nested here means nested everywhere.
            _ => return,
        };
    }
    let leaf = Leaf::of(&last.kind()).expect("a scalar path");
    node.note_oneof(last);
    if let Act::Leaf(slots, _) = node.entry(last.number(), || Act::Leaf(Vec::new(), leaf)) {
        slots.push(slot);
    }
}

/// The values of one decoded message, reused from message to message.
#[derive(Debug, Default)]
pub(super) struct Projected {
    pub(super) top: Vec<PVal>,
    objects: Vec<Vec<PVal>>,
    n_objects: usize,
}

impl Projected {
    /// The decoded objects' slots.
    pub(super) fn objects(&self) -> &[Vec<PVal>] {
        &self.objects[..self.n_objects]
    }
}

struct Walk<'a, 'o> {
    data: &'a [u8],
    pos: usize,
    plan: &'a Plan,
    out: &'o mut Projected,
}

impl Walk<'_, '_> {
    #[inline]
    fn varint(&mut self) -> Result<u64, String> {
        let mut v = 0u64;
        for i in 0..10 {
            let b = *self.data.get(self.pos).ok_or("truncated varint")?;
            self.pos += 1;
            if i == 9 && b > 1 {
                return Err("varint over 64 bits".into());
            }
            v |= ((b & 0x7f) as u64) << (7 * i);
            if b < 0x80 {
                return Ok(v);
            }
        }
        Err("varint over 64 bits".into())
    }

    /// A field's key: its number and wire type (as prost: the key fits 32 bits, the number
    /// is not 0).
    #[inline]
    fn key(&mut self) -> Result<(u32, u8), String> {
        let key = u32::try_from(self.varint()?).map_err(|_| "a key over 32 bits")?;
        if key >> 3 == 0 {
            return Err("field number 0".into());
        }
        Ok((key >> 3, (key & 7) as u8))
    }

    #[inline]
    fn take(&mut self, n: u64, end: usize) -> Result<(usize, usize), String> {
        let start = self.pos;
        let stop = usize::try_from(n)
            .ok()
            .and_then(|n| start.checked_add(n))
            .filter(|&s| s <= end)
            .ok_or("a field runs past the end of its message")?;
        self.pos = stop;
        Ok((start, stop))
    }

    #[inline]
    fn fixed<const N: usize>(&mut self, end: usize) -> Result<[u8; N], String> {
        let (s, e) = self.take(N as u64, end)?;
        Ok(self.data[s..e].try_into().expect("N bytes"))
    }

    /// Reads fields until `end`, or until the end of group `group`; into the top-level slots,
    /// or object `obj`'s.
    fn message(
        &mut self,
        node: &Node,
        end: usize,
        group: Option<u32>,
        obj: Option<usize>,
    ) -> Result<(), String> {
        while self.pos < end {
            let (number, wire) = self.key()?;
            if wire == EGROUP {
                return match group {
                    Some(g) if g == number => Ok(()),
                    _ => Err(format!("end of group {number} where none is open")),
                };
            }
            for &(seen, wanted) in &node.resets {
                if seen == number
                    && let Some(a) = node.get(wanted)
                {
                    self.reset(a, obj);
                }
            }
            match node.get(number) {
                None => self.skip(wire, number, end, 0)?,
                Some(Act::Leaf(slots, leaf)) => {
                    if wire != leaf.wire() {
                        return Err(format!(
                            "field {number} has wire type {wire}, not {}",
                            leaf.wire()
                        ));
                    }
                    let v = self.leaf(*leaf, end)?;
                    let target = match obj {
                        None => &mut self.out.top,
                        Some(k) => &mut self.out.objects[k],
                    };
                    for &s in slots {
                        target[s as usize] = v;
                    }
                }
                Some(Act::Nested(inner, is_group)) => {
                    self.sub(inner, wire, number, *is_group, end, obj)?;
                }
                Some(Act::List(inner, is_group)) => {
                    let k = self.out.n_objects;
                    if k == MAX_OBJECTS {
                        return Err(format!("more than {MAX_OBJECTS} objects in one message"));
                    }
                    if k == self.out.objects.len() {
                        self.out.objects.push(Vec::new());
                    }
                    let slot = &mut self.out.objects[k];
                    slot.clear();
                    slot.extend_from_slice(&self.plan.obj_defaults);
                    self.out.n_objects += 1;
                    self.sub(inner, wire, number, *is_group, end, Some(k))?;
                }
            }
        }
        match group {
            Some(g) => Err(format!("group {g} is not closed")),
            None if self.pos == end => Ok(()),
            None => Err("a field runs past the end of its message".into()),
        }
    }

    /// Sets what `act` fills back to its defaults (a oneof member cleared by a sibling): its
    /// slots, the slots under a nested message, the objects of the list.
    fn reset(&mut self, act: &Act, obj: Option<usize>) {
        match act {
            Act::Leaf(slots, _) => {
                let (target, defaults) = match obj {
                    None => (&mut self.out.top, &self.plan.top_defaults),
                    Some(k) => (&mut self.out.objects[k], &self.plan.obj_defaults),
                };
                for &s in slots {
                    target[s as usize] = defaults[s as usize];
                }
            }
            Act::Nested(inner, _) => {
                for (_, a) in &inner.fields {
                    self.reset(a, obj);
                }
            }
            Act::List(..) => self.out.n_objects = 0,
        }
    }

    /// A wanted message field: length-delimited, or a group.
    fn sub(
        &mut self,
        inner: &Node,
        wire: u8,
        number: u32,
        is_group: bool,
        end: usize,
        obj: Option<usize>,
    ) -> Result<(), String> {
        match (wire, is_group) {
            (LEN, false) => {
                // Walk the sub-message's bytes; `message` ends exactly at their end.
                let n = self.varint()?;
                let (start, stop) = self.take(n, end)?;
                self.pos = start;
                self.message(inner, stop, None, obj)
            }
            (SGROUP, true) => self.message(inner, end, Some(number), obj),
            _ => Err(format!(
                "field {number} has wire type {wire}, not {}",
                if is_group { SGROUP } else { LEN }
            )),
        }
    }

    #[inline]
    fn leaf(&mut self, leaf: Leaf, end: usize) -> Result<PVal, String> {
        Ok(match leaf {
            Leaf::Double => PVal::F64(f64::from_le_bytes(self.fixed(end)?)),
            Leaf::Float => PVal::F32(f32::from_le_bytes(self.fixed(end)?)),
            Leaf::Fixed64 => PVal::U64(u64::from_le_bytes(self.fixed(end)?)),
            Leaf::Sfixed64 => PVal::I64(i64::from_le_bytes(self.fixed(end)?)),
            Leaf::Fixed32 => PVal::U32(u32::from_le_bytes(self.fixed(end)?)),
            Leaf::Sfixed32 => PVal::I32(i32::from_le_bytes(self.fixed(end)?)),
            Leaf::Int32 => PVal::I32(self.varint()? as i32),
            Leaf::Int64 => PVal::I64(self.varint()? as i64),
            Leaf::Uint32 => PVal::U32(self.varint()? as u32),
            Leaf::Uint64 => PVal::U64(self.varint()?),
            Leaf::Sint32 => {
                let n = self.varint()? as u32;
                PVal::I32(((n >> 1) as i32) ^ -((n & 1) as i32))
            }
            Leaf::Sint64 => {
                let n = self.varint()?;
                PVal::I64(((n >> 1) as i64) ^ -((n & 1) as i64))
            }
            Leaf::Bool => PVal::Bool(self.varint()? != 0),
            Leaf::Enum => PVal::Enum(self.varint()? as i32),
            Leaf::String => {
                let n = self.varint()?;
                let (s, e) = self.take(n, end)?;
                std::str::from_utf8(&self.data[s..e]).map_err(|_| "a string is not UTF-8")?;
                PVal::Str(s as u32, e as u32)
            }
            Leaf::Bytes => {
                let n = self.varint()?;
                self.take(n, end)?;
                PVal::Bytes
            }
        })
    }

    /// Steps over a field nobody reads.
    fn skip(&mut self, wire: u8, number: u32, end: usize, depth: usize) -> Result<(), String> {
        match wire {
            VARINT => {
                self.varint()?;
            }
            I64 => {
                self.take(8, end)?;
            }
            I32 => {
                self.take(4, end)?;
            }
            LEN => {
                let n = self.varint()?;
                self.take(n, end)?;
            }
            SGROUP => {
                if depth >= MAX_GROUP_DEPTH {
                    return Err("groups nested too deep".into());
                }
                loop {
                    if self.pos >= end {
                        return Err(format!("group {number} is not closed"));
                    }
                    let (n, w) = self.key()?;
                    if w == EGROUP {
                        if n == number {
                            return Ok(());
                        }
                        return Err(format!("end of group {n} inside group {number}"));
                    }
                    self.skip(w, n, end, depth + 1)?;
                }
            }
            EGROUP => return Err(format!("end of group {number} where none is open")),
            w => return Err(format!("wire type {w} does not exist")),
        }
        Ok(())
    }
}
