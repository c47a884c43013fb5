//! Decoding one ROS message (CDR or ROS 1 serialisation) by walking its compiled [`Schema`].
//!
//! Hand-written because no crate decodes both serialisations from a runtime schema without
//! building a map of owned strings per message (`re_ros_msg::deserialize` does, for CDR only):
//! here strings borrow the payload and arrays of primitives are kept as byte slices until a
//! field is read, which is what makes large object lists (36-element covariances per object)
//! cheap to walk. Every length is checked against the bytes left before anything is allocated.

use super::schema::{MAX_DEPTH, Prim, Schema, Ty, Wire};

/// A decoded value; strings and primitive arrays borrow the payload.
#[derive(Debug, Clone, PartialEq)]
pub enum Val<'a> {
    F(f64),
    I(i64),
    U(u64),
    B(bool),
    S(&'a str),
    /// Primitive array: element type, big-endian, raw bytes.
    Prims(Prim, bool, &'a [u8]),
    Arr(Vec<Val<'a>>),
    /// Struct: type index into the schema, field values in schema order.
    Msg(usize, Vec<Val<'a>>),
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
    /// Element `i` of an array (primitive arrays decoded on access).
    pub fn index(&self, i: usize) -> Option<Val<'a>> {
        match self {
            Val::Arr(v) => v.get(i).cloned(),
            Val::Prims(p, be, b) => {
                let n = p.size();
                let s = b.get(i.checked_mul(n)?..i.checked_add(1)?.checked_mul(n)?)?;
                Some(prim_value(*p, *be, s))
            }
            _ => None,
        }
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    pub fn len(&self) -> usize {
        match self {
            Val::Arr(v) => v.len(),
            Val::Prims(p, _, b) => b.len() / p.size(),
            _ => 0,
        }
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

/// Decodes one message of `schema` from `data`.
pub fn decode<'a>(schema: &Schema, data: &'a [u8]) -> Result<Val<'a>, String> {
    let mut r = match schema.wire {
        Wire::Ros1 => Reader {
            b: data,
            pos: 0,
            origin: 0,
            be: false,
            max_align: 0,
            cdr: false,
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
            }
        }
    };
    r.value(schema, &Ty::Struct(schema.root), 0)
}

struct Reader<'a> {
    b: &'a [u8],
    pos: usize,
    origin: usize,
    be: bool,
    /// 0: no alignment (ROS 1).
    max_align: usize,
    cdr: bool,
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

    fn value(&mut self, s: &Schema, ty: &Ty, depth: usize) -> Result<Val<'a>, String> {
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
                let n = self.count(1, "string")?;
                let raw = self.take(n)?;
                // CDR strings end in NUL and count it (an empty one may be written as length
                // 0, as Fast-CDR and Foxglove's reader accept); ROS 1 strings have no NUL.
                let raw = if self.cdr && n > 0 {
                    raw.strip_suffix(&[0])
                        .ok_or_else(|| format!("string of {n} bytes without its terminating NUL"))?
                } else {
                    raw
                };
                std::str::from_utf8(raw)
                    .map(Val::S)
                    .map_err(|e| format!("string is not UTF-8: {e}"))
            }
            Ty::Array(e, fixed) => {
                // Elements of no size still count one byte each against what is left, so that
                // a schema cannot make a message expand into billions of empty values.
                let min = s.min_size(e).max(1);
                let n = match fixed {
                    Some(n) => {
                        if n.saturating_mul(min) > self.left() {
                            return Err(format!(
                                "array of {n} elements needs {} bytes, {} are left",
                                n.saturating_mul(min),
                                self.left()
                            ));
                        }
                        *n
                    }
                    None => self.count(min, "sequence")?,
                };
                if let Ty::P(p) = **e {
                    if n > 0 {
                        self.align(p.size());
                    }
                    let b = self.take(n * p.size())?;
                    return Ok(Val::Prims(p, self.be, b));
                }
                let mut v = Vec::with_capacity(n);
                for _ in 0..n {
                    v.push(self.value(s, e, depth + 1)?);
                }
                Ok(Val::Arr(v))
            }
            Ty::Struct(i) => {
                let t = &s.types[*i];
                let mut v = Vec::with_capacity(t.fields.len());
                for f in &t.fields {
                    v.push(
                        self.value(s, &f.ty, depth + 1)
                            .map_err(|e| at(&f.name, e))?,
                    );
                }
                Ok(Val::Msg(*i, v))
            }
        }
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

/// Decodes one message and names the failing field: `field `a.b`: why`.
pub fn decode_named<'a>(schema: &Schema, data: &'a [u8]) -> Result<Val<'a>, String> {
    decode(schema, data).map_err(|e| match e.strip_prefix('@') {
        Some(rest) => match rest.split_once(": ") {
            Some((path, why)) => format!("field `{path}`: {why}"),
            None => rest.to_string(),
        },
        None => e,
    })
}
