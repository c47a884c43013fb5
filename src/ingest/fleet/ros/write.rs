//! Encoding ROS messages (CDR little-endian, or ROS 1) from JSON-like values by walking the
//! same compiled [`Schema`] the decoder walks: `cf-scan convert --format ros2` and the tests'
//! logs. Fields missing from the value are written as zeros / empty.

use serde_json::Value as J;

use super::schema::{Prim, Schema, Ty, Wire};

/// Encodes `v` (an object keyed by field name) as one message of `schema`.
pub fn encode(schema: &Schema, v: &J) -> Result<Vec<u8>, String> {
    let mut w = W {
        out: Vec::with_capacity(256),
        origin: 0,
        align: schema.wire == Wire::Cdr,
    };
    if w.align {
        w.out.extend_from_slice(&[0, 1, 0, 0]);
        w.origin = 4;
    }
    w.value(schema, &Ty::Struct(schema.root), v)?;
    Ok(w.out)
}

struct W {
    out: Vec<u8>,
    origin: usize,
    align: bool,
}

impl W {
    fn pad(&mut self, n: usize) {
        if self.align {
            while !(self.out.len() - self.origin).is_multiple_of(n) {
                self.out.push(0);
            }
        }
    }
    fn u32(&mut self, x: u32) {
        self.pad(4);
        self.out.extend_from_slice(&x.to_le_bytes());
    }
    fn prim(&mut self, p: Prim, v: &J) -> Result<(), String> {
        self.pad(p.size());
        let f = v.as_f64().unwrap_or(0.0);
        let i = v
            .as_i64()
            .or_else(|| v.as_u64().map(|u| u as i64))
            .or_else(|| v.as_bool().map(i64::from))
            .unwrap_or(f as i64);
        let o = &mut self.out;
        match p {
            Prim::Bool => o.push(u8::from(v.as_bool().unwrap_or(i != 0))),
            Prim::I8 => o.push(i as i8 as u8),
            Prim::U8 => o.push(i as u8),
            Prim::I16 => o.extend_from_slice(&(i as i16).to_le_bytes()),
            Prim::U16 => o.extend_from_slice(&(i as u16).to_le_bytes()),
            Prim::I32 => o.extend_from_slice(&(i as i32).to_le_bytes()),
            Prim::U32 => o.extend_from_slice(&(i as u32).to_le_bytes()),
            Prim::I64 => o.extend_from_slice(&i.to_le_bytes()),
            Prim::U64 => o.extend_from_slice(&v.as_u64().unwrap_or(i as u64).to_le_bytes()),
            Prim::F32 => o.extend_from_slice(&(f as f32).to_le_bytes()),
            Prim::F64 => o.extend_from_slice(&f.to_le_bytes()),
        }
        Ok(())
    }
    fn value(&mut self, s: &Schema, ty: &Ty, v: &J) -> Result<(), String> {
        match ty {
            Ty::P(p) => self.prim(*p, v),
            Ty::Str => {
                let t = v.as_str().unwrap_or("");
                let cdr = self.align;
                self.u32((t.len() + usize::from(cdr)) as u32);
                self.out.extend_from_slice(t.as_bytes());
                if cdr {
                    self.out.push(0);
                }
                Ok(())
            }
            Ty::Array(e, fixed) => {
                let empty = Vec::new();
                let items = v.as_array().unwrap_or(&empty);
                let n = match fixed {
                    Some(n) => {
                        if items.len() > *n {
                            return Err(format!("{} elements for an array of {n}", items.len()));
                        }
                        *n
                    }
                    None => {
                        self.u32(items.len() as u32);
                        items.len()
                    }
                };
                for k in 0..n {
                    self.value(s, e, items.get(k).unwrap_or(&J::Null))?;
                }
                Ok(())
            }
            Ty::Struct(i) => {
                for f in &s.types[*i].fields {
                    self.value(s, &f.ty, v.get(&f.name).unwrap_or(&J::Null))
                        .map_err(|e| format!("{}: {e}", f.name))?;
                }
                Ok(())
            }
        }
    }
}
