//! Decoding one ROS message (CDR or ROS 1 serialisation) by walking its compiled [`Schema`].
//!
//! Hand-written because no crate decodes both serialisations from a runtime schema without
//! building a map of owned strings per message (`re_ros_msg::deserialize` does, for CDR only).
//! Here a message decodes into one flat vector of values (allocated once per message when the
//! previous message's size is a good guess, never per struct), strings borrow the payload,
//! arrays of primitives stay byte slices until an element is read, and a [`Need`] (the fields
//! a layout reads, compiled once per channel) makes every other field a skip over its bytes: a
//! 36-double covariance is one bounds check, a struct nobody reads allocates nothing. Every
//! length is checked against the bytes left before anything is allocated, in skipped fields
//! too (where strings are not checked for UTF-8: nobody reads them); and the values decoded or
//! skipped per message are bounded by a budget proportional to its size, so that a schema of
//! empty types nested deep cannot expand a few bytes into billions of values.

use super::schema::{MAX_DEPTH, Prim, Schema, Ty, Wire};

/// A decoded value; strings and primitive arrays borrow the payload, structs and arrays of
/// non-primitives index into [`Decoded::vals`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Val<'a> {
    F(f64),
    I(i64),
    U(u64),
    B(bool),
    S(&'a str),
    /// Primitive array: element type, big-endian, raw bytes.
    Prims(Prim, bool, &'a [u8]),
    /// Array of non-primitives: its elements are `vals[start..start + len]`.
    Arr {
        start: usize,
        len: usize,
    },
    /// Struct: its fields, in schema order, are `vals[start..start + len]`.
    Msg {
        start: usize,
        len: usize,
    },
    /// A field the [`Need`] does not read (its bytes were skipped).
    Skip,
}

/// Which fields of a message to decode; the others are skipped.
#[derive(Debug, Clone, PartialEq)]
pub enum Need {
    /// The whole value.
    All,
    /// A struct (or each element of an array of structs): per field, in schema order, what of
    /// it to decode (`None`: skip it).
    Fields(Vec<Option<Need>>),
}

impl Need {
    /// Adds the field path `fields` (field indices from the root, array elements implied) of
    /// `schema`, starting at struct `t`.
    pub fn add(&mut self, schema: &Schema, mut t: usize, fields: &[usize]) {
        let Some((&first, rest)) = fields.split_first() else {
            *self = Need::All;
            return;
        };
        let n = schema.types[t].fields.len();
        let fs = match self {
            Need::All => return,
            Need::Fields(fs) => fs,
        };
        fs.resize(n, None);
        let Some(slot) = fs.get_mut(first) else {
            return;
        };
        let mut ty = &schema.types[t].fields[first].ty;
        while let Ty::Array(e, _) = ty {
            ty = e;
        }
        match ty {
            Ty::Struct(i) if !rest.is_empty() => {
                t = *i;
                slot.get_or_insert_with(|| Need::Fields(Vec::new()))
                    .add(schema, t, rest);
            }
            _ => *slot = Some(Need::All),
        }
    }
}

/// One decoded message: the root value and the values it indexes.
#[derive(Debug, Clone)]
pub struct Decoded<'a> {
    pub root: Val<'a>,
    pub vals: Vec<Val<'a>>,
}

impl<'a> Decoded<'a> {
    /// Field `i` of struct value `v`.
    pub fn field(&self, v: Val<'a>, i: usize) -> Option<Val<'a>> {
        match v {
            Val::Msg { start, len } if i < len => self.vals.get(start.checked_add(i)?).copied(),
            _ => None,
        }
    }
    /// The elements of a non-primitive array value (empty for anything else).
    pub fn elems(&self, v: Val<'a>) -> &[Val<'a>] {
        match v {
            Val::Arr { start, len } => start
                .checked_add(len)
                .and_then(|end| self.vals.get(start..end))
                .unwrap_or(&[]),
            _ => &[],
        }
    }
    /// Element `i` of an array value (primitive arrays decoded on access).
    pub fn index(&self, v: Val<'a>, i: usize) -> Option<Val<'a>> {
        match v {
            Val::Arr { start, len } if i < len => self.vals.get(start.checked_add(i)?).copied(),
            Val::Prims(p, be, b) => {
                let n = p.size();
                let s = b.get(i.checked_mul(n)?..i.checked_add(1)?.checked_mul(n)?)?;
                Some(prim_value(p, be, s))
            }
            _ => None,
        }
    }
}

impl<'a> Val<'a> {
    pub fn as_f64(&self) -> Option<f64> {
        match self {
            Val::F(x) => Some(*x),
            Val::I(x) => Some(*x as f64),
            Val::U(x) => Some(*x as f64),
            _ => None,
        }
    }
    pub fn as_i64(&self) -> Option<i64> {
        match self {
            Val::I(x) => Some(*x),
            Val::U(x) => i64::try_from(*x).ok(),
            Val::F(x) if x.fract() == 0.0 && x.abs() < 9e15 => Some(*x as i64),
            Val::B(b) => Some(i64::from(*b)),
            _ => None,
        }
    }
    /// Elements of an array value.
    pub fn len(&self) -> usize {
        match self {
            Val::Arr { len, .. } => *len,
            Val::Prims(p, _, b) => b.len() / p.size(),
            _ => 0,
        }
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// The raw bytes of a `uint8`/`int8` array (UUIDs).
    pub fn bytes(&self) -> Option<&'a [u8]> {
        match self {
            Val::Prims(Prim::U8 | Prim::I8, _, b) => Some(b),
            _ => None,
        }
    }
}

fn prim_value(p: Prim, be: bool, s: &[u8]) -> Val<'static> {
    macro_rules! num {
        ($t:ty) => {{
            let a: [u8; std::mem::size_of::<$t>()] = s.try_into().expect("sized slice");
            if be {
                <$t>::from_be_bytes(a)
            } else {
                <$t>::from_le_bytes(a)
            }
        }};
    }
    match p {
        Prim::Bool => Val::B(s[0] != 0),
        Prim::I8 => Val::I(s[0] as i8 as i64),
        Prim::U8 => Val::U(s[0] as u64),
        Prim::I16 => Val::I(num!(i16) as i64),
        Prim::U16 => Val::U(num!(u16) as u64),
        Prim::I32 => Val::I(num!(i32) as i64),
        Prim::U32 => Val::U(num!(u32) as u64),
        Prim::I64 => Val::I(num!(i64)),
        Prim::U64 => Val::U(num!(u64)),
        Prim::F32 => Val::F(num!(f32) as f64),
        Prim::F64 => Val::F(num!(f64)),
    }
}

/// Decodes the fields `need` reads of one message of `schema` from `data`; `capacity`: a
/// guess of the number of values (the previous message's), to allocate once.
pub fn decode<'a>(
    schema: &Schema,
    data: &'a [u8],
    need: &Need,
    capacity: usize,
) -> Result<Decoded<'a>, String> {
    let mut r = match schema.wire {
        Wire::Ros1 => Reader {
            b: data,
            pos: 0,
            origin: 0,
            be: false,
            max_align: 0,
            cdr: false,
            vals: Vec::with_capacity(capacity.min(budget(data.len()))),
            budget: budget(data.len()),
        },
        Wire::Cdr => {
            let h = data.get(..4).ok_or_else(|| {
                format!(
                    "{} bytes: shorter than the CDR encapsulation header",
                    data.len()
                )
            })?;
            // Representation identifier (OMG DDS-XTypes 7.6.3.1.2): plain CDR (XCDR1) aligns
            // 8-byte primitives to 8, plain CDR2 to 4; the others need member headers.
            let (be, max_align) = match (h[0], h[1]) {
                (0, 0) => (true, 8),
                (0, 1) => (false, 8),
                (a, b) => {
                    // XCDR2 (0x0006.., as Cyclone DDS can publish) puts DHEADERs before
                    // non-primitive sequences: refused rather than misread.
                    return Err(format!(
                        "CDR encapsulation 0x{a:02x}{b:02x} is not read (plain CDR, 0x0000/0x0001, is)"
                    ));
                }
            };
            Reader {
                b: data,
                pos: 4,
                origin: 4,
                be,
                max_align,
                cdr: true,
                vals: Vec::with_capacity(capacity.min(budget(data.len()))),
                budget: budget(data.len()),
            }
        }
    };
    let root = r.value(schema, &Ty::Struct(schema.root), 0, need)?;
    Ok(Decoded { root, vals: r.vals })
}

struct Reader<'a> {
    b: &'a [u8],
    pos: usize,
    origin: usize,
    be: bool,
    /// 0: no alignment (ROS 1).
    max_align: usize,
    cdr: bool,
    vals: Vec<Val<'a>>,
    /// Values left to decode or skip in this message.
    budget: usize,
}

/// Values a message of `n` bytes may decode or skip: every value but an empty struct or array
/// takes at least a byte, so real messages stay far below (a struct of k one-byte fields is
/// k + 1 values in k bytes).
fn budget(n: usize) -> usize {
    n.saturating_mul(16).saturating_add(4096)
}

impl<'a> Reader<'a> {
    fn align(&mut self, n: usize) {
        if self.max_align == 0 {
            return;
        }
        let a = n.min(self.max_align);
        let off = (self.pos - self.origin) % a;
        if off != 0 {
            self.pos += a - off;
        }
    }
    fn take(&mut self, n: usize) -> Result<&'a [u8], String> {
        let end = self
            .pos
            .checked_add(n)
            .filter(|e| *e <= self.b.len())
            .ok_or_else(|| {
                format!(
                    "needs {n} bytes at offset {}, the message has {}",
                    self.pos,
                    self.b.len()
                )
            })?;
        let s = &self.b[self.pos..end];
        self.pos = end;
        Ok(s)
    }
    fn left(&self) -> usize {
        self.b.len().saturating_sub(self.pos)
    }
    fn u32(&mut self) -> Result<u32, String> {
        self.align(4);
        let s: [u8; 4] = self.take(4)?.try_into().expect("4 bytes");
        Ok(if self.be {
            u32::from_be_bytes(s)
        } else {
            u32::from_le_bytes(s)
        })
    }
    /// A sequence or string length, checked against what is left.
    fn count(&mut self, min_each: usize, what: &str) -> Result<usize, String> {
        let n = self.u32()? as usize;
        if n.saturating_mul(min_each.max(1)) > self.left() {
            return Err(format!(
                "{what} of {n} elements at offset {} needs at least {} bytes, {} are left",
                self.pos,
                n.saturating_mul(min_each.max(1)),
                self.left()
            ));
        }
        Ok(n)
    }

    /// Decodes a value of `ty`; `need` says which parts of a struct to decode.
    fn value(&mut self, s: &Schema, ty: &Ty, depth: usize, need: &Need) -> Result<Val<'a>, String> {
        if depth > MAX_DEPTH {
            return Err(format!("nesting deeper than {MAX_DEPTH}"));
        }
        match ty {
            Ty::P(p) => {
                self.align(p.size());
                let b = self.take(p.size())?;
                Ok(prim_value(*p, self.be, b))
            }
            Ty::Str => {
                let raw = self.string()?;
                std::str::from_utf8(raw)
                    .map(Val::S)
                    .map_err(|e| format!("string is not UTF-8: {e}"))
            }
            Ty::Array(e, fixed) => {
                let n = self.array_len(s, e, *fixed)?;
                if let Ty::P(p) = **e {
                    if n > 0 {
                        self.align(p.size());
                    }
                    let b = self.take(n * p.size())?;
                    return Ok(Val::Prims(p, self.be, b));
                }
                self.charge(n)?;
                let start = self.vals.len();
                self.vals.resize(start + n, Val::Skip);
                for k in 0..n {
                    let v = self.value(s, e, depth + 1, need)?;
                    self.vals[start + k] = v;
                }
                Ok(Val::Arr { start, len: n })
            }
            Ty::Struct(i) => {
                let t = &s.types[*i];
                self.charge(t.fields.len())?;
                let start = self.vals.len();
                self.vals.resize(start + t.fields.len(), Val::Skip);
                for (k, f) in t.fields.iter().enumerate() {
                    let sub = match need {
                        Need::All => Some(&Need::All),
                        Need::Fields(fs) => fs.get(k).and_then(|x| x.as_ref()),
                    };
                    let v = match sub {
                        Some(n) => self.value(s, &f.ty, depth + 1, n),
                        None => self.skip(s, &f.ty, depth + 1).map(|()| Val::Skip),
                    }
                    .map_err(|e| at(&f.name, e))?;
                    self.vals[start + k] = v;
                }
                Ok(Val::Msg {
                    start,
                    len: t.fields.len(),
                })
            }
        }
    }

    /// Counts `n` values (a struct's fields, an array's elements) against the message's budget.
    #[inline]
    fn charge(&mut self, n: usize) -> Result<(), String> {
        match self.budget.checked_sub(n) {
            Some(b) => {
                self.budget = b;
                Ok(())
            }
            None => Err(self.over_budget()),
        }
    }

    #[cold]
    #[inline(never)]
    fn over_budget(&self) -> String {
        format!(
            "a message of {} bytes expands into more than {} values (empty types nested or \
             repeated)",
            self.b.len(),
            budget(self.b.len())
        )
    }

    /// A string's bytes without CDR's terminating NUL.
    fn string(&mut self) -> Result<&'a [u8], String> {
        let n = self.count(1, "string")?;
        let raw = self.take(n)?;
        // CDR strings end in NUL and count it (an empty one may be written as length 0, as
        // Fast-CDR and Foxglove's reader accept); ROS 1 strings have no NUL.
        if self.cdr && n > 0 {
            raw.strip_suffix(&[0])
                .ok_or_else(|| format!("string of {n} bytes without its terminating NUL"))
        } else {
            Ok(raw)
        }
    }

    /// The number of elements of an array of `e`, checked against the bytes left.
    fn array_len(&mut self, s: &Schema, e: &Ty, fixed: Option<usize>) -> Result<usize, String> {
        // Elements of no size still count one byte each against what is left, so that a
        // schema cannot make a message expand into billions of empty values.
        let min = s.min_size(e).max(1);
        match fixed {
            Some(n) => {
                if n.saturating_mul(min) > self.left() {
                    return Err(format!(
                        "array of {n} elements needs {} bytes, {} are left",
                        n.saturating_mul(min),
                        self.left()
                    ));
                }
                Ok(n)
            }
            None => self.count(min, "sequence"),
        }
    }

    /// Moves past a value of `ty` with the same checks as [`Reader::value`] but nothing kept
    /// (strings are not checked for UTF-8: nobody reads them).
    fn skip(&mut self, s: &Schema, ty: &Ty, depth: usize) -> Result<(), String> {
        if depth > MAX_DEPTH {
            return Err(format!("nesting deeper than {MAX_DEPTH}"));
        }
        match ty {
            Ty::P(p) => {
                self.align(p.size());
                self.take(p.size())?;
            }
            Ty::Str => {
                self.string()?;
            }
            Ty::Array(e, fixed) => {
                let n = self.array_len(s, e, *fixed)?;
                if let Ty::P(p) = **e {
                    if n > 0 {
                        self.align(p.size());
                    }
                    self.take(n * p.size())?;
                } else {
                    self.charge(n)?;
                    for _ in 0..n {
                        self.skip(s, e, depth + 1)?;
                    }
                }
            }
            Ty::Struct(i) => {
                self.charge(s.types[*i].fields.len())?;
                for f in &s.types[*i].fields {
                    self.skip(s, &f.ty, depth + 1).map_err(|e| at(&f.name, e))?;
                }
            }
        }
        Ok(())
    }
}

/// Errors name the field path: `a.b: why` from `b: why` (paths are built innermost first and
/// marked with a leading `@` until the message-level caller strips it).
fn at(name: &str, e: String) -> String {
    match e.strip_prefix('@') {
        Some(rest) => format!("@{name}.{rest}"),
        None => format!("@{name}: {e}"),
    }
}

/// Decodes what `need` reads of one message and names the failing field: `field `a.b`: why`.
pub fn decode_need<'a>(
    schema: &Schema,
    data: &'a [u8],
    need: &Need,
    capacity: usize,
) -> Result<Decoded<'a>, String> {
    decode(schema, data, need, capacity).map_err(|e| match e.strip_prefix('@') {
        Some(rest) => match rest.split_once(": ") {
            Some((path, why)) => format!("field `{path}`: {why}"),
            None => rest.to_string(),
        },
        None => e,
    })
}

/// Decodes the whole of one message, naming the failing field (see [`decode_need`]).
pub fn decode_named<'a>(schema: &Schema, data: &'a [u8]) -> Result<Decoded<'a>, String> {
    decode_need(schema, data, &Need::All, 0)
}
