//! `ros2idl` schemas: the OMG IDL that rosidl generates (rosbag2 stores it for types defined in
//! `.idl` files), compiled into the same [`Schema`] table as `.msg` text.
//!
//! Hand-written because no crate in reach parses IDL at run time; only the subset rosidl emits
//! is read: `module`, `struct`, `typedef`, `const` (skipped), `#include` and annotations
//! (skipped), the basic types, `string<N>`, `sequence<T[, N]>` and fixed arrays.

use std::collections::HashMap;

use super::schema::{FieldDef, MAX_DEPTH, Prim, Schema, StructDef, Ty, Wire, normalise};

/// A member's type as written, before resolution.
#[derive(Debug, Clone)]
enum T {
    P(Prim),
    Str,
    Seq(Box<T>),
    Arr(Box<T>, usize),
    Named(String),
}

struct Parsed {
    /// Full name (`pkg::msg::Type`) → members.
    structs: HashMap<String, Vec<(String, T)>>,
    typedefs: HashMap<String, T>,
}

fn tokens(text: &str) -> Result<Vec<String>, String> {
    // Comments and preprocessor lines out.
    let mut clean = String::with_capacity(text.len());
    let mut chars = text.chars().peekable();
    let mut in_str = false;
    while let Some(c) = chars.next() {
        if in_str {
            clean.push(c);
            if c == '\\' {
                if let Some(n) = chars.next() {
                    clean.push(n);
                }
            } else if c == '"' {
                in_str = false;
            }
            continue;
        }
        match c {
            '"' => {
                in_str = true;
                clean.push(c);
            }
            '/' if chars.peek() == Some(&'/') => {
                for n in chars.by_ref() {
                    if n == '\n' {
                        clean.push('\n');
                        break;
                    }
                }
            }
            '/' if chars.peek() == Some(&'*') => {
                chars.next();
                let mut prev = ' ';
                for n in chars.by_ref() {
                    if prev == '*' && n == '/' {
                        break;
                    }
                    prev = n;
                }
                clean.push(' ');
            }
            _ => clean.push(c),
        }
    }
    let mut out = Vec::new();
    for line in clean.lines() {
        let l = line.trim();
        if l.starts_with('#')
            || l.starts_with("IDL:")
            || (l.len() >= 3 && l.chars().all(|c| c == '='))
        {
            continue;
        }
        let mut cur = String::new();
        let mut it = l.chars().peekable();
        while let Some(c) = it.next() {
            if c == '"' {
                // A string literal is one token.
                let mut s = String::from('"');
                while let Some(n) = it.next() {
                    s.push(n);
                    if n == '\\' {
                        if let Some(m) = it.next() {
                            s.push(m);
                        }
                    } else if n == '"' {
                        break;
                    }
                }
                out.push(s);
                continue;
            }
            if c.is_alphanumeric() || c == '_' || c == '.' || c == '-' || c == '+' {
                cur.push(c);
                continue;
            }
            if !cur.is_empty() {
                out.push(std::mem::take(&mut cur));
            }
            if c == ':' && it.peek() == Some(&':') {
                it.next();
                out.push("::".into());
            } else if !c.is_whitespace() {
                out.push(c.to_string());
            }
        }
        if !cur.is_empty() {
            out.push(cur);
        }
    }
    Ok(out)
}

struct P {
    t: Vec<String>,
    i: usize,
    /// Nesting of `sequence<...>` and `module` being parsed (bounded by [`MAX_DEPTH`]).
    depth: usize,
}

impl P {
    fn peek(&self) -> Option<&str> {
        self.t.get(self.i).map(|s| s.as_str())
    }
    fn next(&mut self) -> Result<String, String> {
        let s = self
            .t
            .get(self.i)
            .cloned()
            .ok_or("unexpected end of the IDL")?;
        self.i += 1;
        Ok(s)
    }
    fn expect(&mut self, s: &str) -> Result<(), String> {
        let n = self.next()?;
        if n == s {
            Ok(())
        } else {
            Err(format!("expected `{s}`, found `{n}`"))
        }
    }
    /// Skips `@name` and `@name(...)` annotations.
    fn annotations(&mut self) -> Result<(), String> {
        while self.peek() == Some("@") {
            self.i += 1;
            self.next()?;
            while self.peek() == Some("::") {
                self.i += 1;
                self.next()?;
            }
            if self.peek() == Some("(") {
                let mut depth = 0;
                loop {
                    let n = self.next()?;
                    if n == "(" {
                        depth += 1;
                    } else if n == ")" {
                        depth -= 1;
                        if depth == 0 {
                            break;
                        }
                    }
                }
            }
        }
        Ok(())
    }
    fn scoped(&mut self) -> Result<String, String> {
        let mut s = self.next()?;
        if s == "::" {
            s = self.next()?;
        }
        while self.peek() == Some("::") {
            self.i += 1;
            s = format!("{s}::{}", self.next()?);
        }
        Ok(s)
    }
    fn number(&mut self) -> Result<usize, String> {
        let n = self.next()?;
        n.parse().map_err(|_| format!("`{n}` is not an array size"))
    }
    fn enter(&mut self) -> Result<(), String> {
        self.depth += 1;
        if self.depth > MAX_DEPTH {
            return Err(format!("nesting deeper than {MAX_DEPTH}"));
        }
        Ok(())
    }
    fn ty(&mut self) -> Result<T, String> {
        self.enter()?;
        let t = self.ty_inner();
        self.depth -= 1;
        t
    }
    fn ty_inner(&mut self) -> Result<T, String> {
        let w = self.next()?;
        Ok(match w.as_str() {
            "boolean" => T::P(Prim::Bool),
            "octet" | "char" | "uint8" => T::P(Prim::U8),
            "int8" => T::P(Prim::I8),
            "int16" | "short" => T::P(Prim::I16),
            "uint16" => T::P(Prim::U16),
            "int32" => T::P(Prim::I32),
            "uint32" => T::P(Prim::U32),
            "int64" => T::P(Prim::I64),
            "uint64" => T::P(Prim::U64),
            "float" => T::P(Prim::F32),
            "double" => T::P(Prim::F64),
            "long" => match self.peek() {
                Some("long") => {
                    self.i += 1;
                    T::P(Prim::I64)
                }
                Some("double") => return Err("`long double` is not read".into()),
                _ => T::P(Prim::I32),
            },
            "unsigned" => match self.next()?.as_str() {
                "short" => T::P(Prim::U16),
                "long" => {
                    if self.peek() == Some("long") {
                        self.i += 1;
                        T::P(Prim::U64)
                    } else {
                        T::P(Prim::U32)
                    }
                }
                o => return Err(format!("`unsigned {o}` is not a type")),
            },
            "string" => {
                if self.peek() == Some("<") {
                    self.i += 1;
                    self.next()?;
                    self.expect(">")?;
                }
                T::Str
            }
            "wstring" | "wchar" => return Err(format!("`{w}` fields are not read")),
            "sequence" => {
                self.expect("<")?;
                let e = self.ty()?;
                if self.peek() == Some(",") {
                    self.i += 1;
                    self.next()?;
                }
                self.expect(">")?;
                T::Seq(Box::new(e))
            }
            _ => {
                self.i -= 1;
                T::Named(self.scoped()?)
            }
        })
    }
    /// Module body until `}`; `ns` is the enclosing scope.
    fn body(&mut self, ns: &str, out: &mut Parsed) -> Result<(), String> {
        loop {
            self.annotations()?;
            let Some(w) = self.peek().map(str::to_string) else {
                return Ok(());
            };
            match w.as_str() {
                "}" => return Ok(()),
                ";" => self.i += 1,
                "module" => {
                    self.i += 1;
                    let name = self.next()?;
                    self.expect("{")?;
                    self.enter()?;
                    self.body(&join(ns, &name), out)?;
                    self.depth -= 1;
                    self.expect("}")?;
                }
                "struct" => {
                    self.i += 1;
                    let name = self.next()?;
                    self.expect("{")?;
                    let mut members = Vec::new();
                    loop {
                        self.annotations()?;
                        if self.peek() == Some("}") {
                            self.i += 1;
                            break;
                        }
                        let ty = self.ty()?;
                        loop {
                            let fname = self.next()?;
                            let mut t = ty.clone();
                            let mut dims = Vec::new();
                            while self.peek() == Some("[") {
                                self.i += 1;
                                dims.push(self.number()?);
                                self.expect("]")?;
                            }
                            for d in dims.into_iter().rev() {
                                t = T::Arr(Box::new(t), d);
                            }
                            members.push((fname, t));
                            match self.next()?.as_str() {
                                "," => continue,
                                ";" => break,
                                o => {
                                    return Err(format!(
                                        "expected `;` after a member, found `{o}`"
                                    ));
                                }
                            }
                        }
                    }
                    out.structs.insert(join(ns, &name), members);
                }
                "typedef" => {
                    self.i += 1;
                    let ty = self.ty()?;
                    let name = self.next()?;
                    let mut t = ty;
                    let mut dims = Vec::new();
                    while self.peek() == Some("[") {
                        self.i += 1;
                        dims.push(self.number()?);
                        self.expect("]")?;
                    }
                    for d in dims.into_iter().rev() {
                        t = T::Arr(Box::new(t), d);
                    }
                    out.typedefs.insert(join(ns, &name), t);
                }
                "const" | "enum" => while self.next()? != ";" {},
                o => return Err(format!("unexpected `{o}` in module `{ns}`")),
            }
        }
    }
}

fn join(ns: &str, name: &str) -> String {
    if ns.is_empty() {
        name.to_string()
    } else {
        format!("{ns}::{name}")
    }
}

/// Compiles the `ros2idl` schema record `name` (`pkg/msg/Type`) with `text` for CDR.
pub fn compile(name: &str, text: &str) -> Result<Schema, String> {
    let mut p = P {
        t: tokens(text)?,
        i: 0,
        depth: 0,
    };
    let mut parsed = Parsed {
        structs: HashMap::new(),
        typedefs: HashMap::new(),
    };
    p.body("", &mut parsed)
        .map_err(|e| format!("schema `{name}` (ros2idl) does not parse: {e}"))?;
    if p.i < p.t.len() {
        return Err(format!(
            "schema `{name}` (ros2idl) does not parse: unexpected `{}`",
            p.t[p.i]
        ));
    }
    let root = name.trim().replace('/', "::");
    let mut c = C {
        p: &parsed,
        types: Vec::new(),
        index: HashMap::new(),
        visiting: Vec::new(),
    };
    let r = c.struct_of(&root)?;
    Ok(Schema {
        types: c.types,
        root: r,
        wire: Wire::Cdr,
    })
}

struct C<'a> {
    p: &'a Parsed,
    types: Vec<StructDef>,
    index: HashMap<String, usize>,
    visiting: Vec<String>,
}

impl C<'_> {
    fn struct_of(&mut self, full: &str) -> Result<usize, String> {
        if let Some(i) = self.index.get(full) {
            return Ok(*i);
        }
        if self.visiting.iter().any(|v| v == full) || self.visiting.len() >= MAX_DEPTH {
            return Err(format!("type `{full}` contains itself or nests too deep"));
        }
        let members = self
            .p
            .structs
            .get(full)
            .ok_or_else(|| format!("type `{full}` is used but not defined in the schema"))?;
        self.visiting.push(full.to_string());
        let scope = full.rsplit_once("::").map_or("", |(s, _)| s).to_string();
        let mut fields = Vec::new();
        for (n, t) in members {
            let ty = self
                .resolve(&scope, t, 0)
                .map_err(|e| format!("{full}.{n}: {e}"))?;
            fields.push(FieldDef {
                name: n.clone(),
                ty,
            });
        }
        self.visiting.pop();
        let schema_like = Schema {
            types: std::mem::take(&mut self.types),
            root: 0,
            wire: Wire::Cdr,
        };
        let min = fields
            .iter()
            .map(|f| schema_like.min_size(&f.ty))
            .fold(0usize, usize::saturating_add);
        self.types = schema_like.types;
        let i = self.types.len();
        self.types.push(StructDef {
            name: normalise(&full.replace("::", "/")),
            fields,
            min_size: min,
        });
        self.index.insert(full.to_string(), i);
        Ok(i)
    }

    /// `depth` counts typedefs and element types followed (a typedef cycle ends here).
    fn resolve(&mut self, scope: &str, t: &T, depth: usize) -> Result<Ty, String> {
        if depth > MAX_DEPTH {
            return Err(format!(
                "typedefs nest more than {MAX_DEPTH} deep (a cycle?)"
            ));
        }
        Ok(match t {
            T::P(p) => Ty::P(*p),
            T::Str => Ty::Str,
            T::Seq(e) => Ty::Array(Box::new(self.resolve(scope, e, depth + 1)?), None),
            T::Arr(e, n) => Ty::Array(Box::new(self.resolve(scope, e, depth + 1)?), Some(*n)),
            T::Named(n) => {
                // The innermost enclosing scope that defines the name.
                let mut s = scope.to_string();
                loop {
                    let full = join(&s, n);
                    if let Some(td) = self.p.typedefs.get(&full) {
                        let td = td.clone();
                        return self.resolve(&s, &td, depth + 1);
                    }
                    if self.p.structs.contains_key(&full) {
                        return Ok(Ty::Struct(self.struct_of(&full)?));
                    }
                    if s.is_empty() {
                        return Err(format!("type `{n}` is not defined in the schema"));
                    }
                    s = s
                        .rsplit_once("::")
                        .map_or(String::new(), |(a, _)| a.to_string());
                }
            }
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// rosidl's IDL for a message with a header, a typedef'd fixed array, a bounded sequence of
    /// structs, a bounded string, constants and annotations: the same layout as its `.msg`.
    #[test]
    fn rosidl_idl_compiles_to_the_msg_layout() {
        let idl = r#"// generated from rosidl_adapter/resource/msg.idl.em
#include "std_msgs/msg/Header.idl"

module my_msgs {
  module msg {
    module Track_Constants {
      const uint8 CAR = 1;
    };
    typedef double double__4[4];
    @verbatim (language="comment", text=
      "A track." "\n" "Two lines.")
    struct Track {
      @default (value=0)
      uint32 id;
      double__4 box;
      string<8> label;
      sequence<int16, 3> votes;
    };
    struct Tracks {
      std_msgs::msg::Header header;
      sequence<my_msgs::msg::Track> tracks;
    };
  };
};
================================================================================
IDL: std_msgs/msg/Header
module std_msgs { module msg {
  struct Header { builtin_interfaces::msg::Time stamp; string frame_id; };
}; };
================================================================================
IDL: builtin_interfaces/msg/Time
module builtin_interfaces { module msg { struct Time { int32 sec; uint32 nanosec; }; }; };
"#;
        let a = compile("my_msgs/msg/Tracks", idl).unwrap();
        let msg = "std_msgs/Header header\nTrack[] tracks\n================================================================================\nMSG: my_msgs/Track\nuint8 CAR=1\nuint32 id\nfloat64[4] box\nstring<=8 label\nint16[<=3] votes\n================================================================================\nMSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n";
        let b = Schema::compile("my_msgs/msg/Tracks", msg, Wire::Cdr).unwrap();
        let shape = |s: &Schema| {
            let mut v: Vec<(String, Vec<(String, String)>)> = s
                .types
                .iter()
                .map(|t| {
                    (
                        t.name.clone(),
                        t.fields
                            .iter()
                            .map(|f| (f.name.clone(), format!("{:?}", strip(&f.ty, s))))
                            .collect(),
                    )
                })
                .collect();
            v.sort();
            v
        };
        fn strip(t: &Ty, s: &Schema) -> String {
            match t {
                Ty::Struct(i) => s.types[*i].name.clone(),
                Ty::Array(e, n) => format!("[{}; {n:?}]", strip(e, s)),
                o => format!("{o:?}"),
            }
        }
        assert_eq!(shape(&a), shape(&b));
        assert!(compile("my_msgs/msg/Missing", idl).is_err());
        // A typedef cycle and absurd nesting are errors, not a stack overflow.
        let cycle = "module a { module msg { typedef B A; typedef A B; struct S { A x; }; }; };";
        assert!(compile("a/msg/S", cycle).unwrap_err().contains("deep"));
        let deep = format!(
            "module a {{ module msg {{ struct S {{ {}int32{} x; }}; }}; }};",
            "sequence<".repeat(10_000),
            ">".repeat(10_000)
        );
        assert!(compile("a/msg/S", &deep).unwrap_err().contains("deeper"));
        let modules = format!("{}{}", "module a { ".repeat(10_000), "};".repeat(10_000));
        assert!(compile("a/msg/S", &modules).is_err());
        assert!(
            compile(
                "x/msg/Y",
                "module x { module msg { struct Y { foo bar; }; }; };"
            )
            .unwrap_err()
            .contains("foo")
        );
    }
}
