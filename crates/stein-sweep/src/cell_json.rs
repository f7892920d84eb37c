//! Reading stored cells back exactly, NaN included.
//!
//! serde_json writes every finite `f64` in its shortest round-trip form and,
//! with the workspace's `float_roundtrip` feature, reads it back bit for bit.
//! What it cannot read back is a NaN: JSON has none, serde_json writes every
//! non-finite float as `null`, and its reader rejects `null` where a float is
//! expected. A cell's metrics are NaN where a quantity is undefined (a run that
//! never reached a threshold), so cells are read with this reader instead: it
//! parses the JSON text into a tree that keeps numbers as text, converts them
//! with the standard library (`str::parse`, correctly rounded), and reads a
//! `null` where a float is expected as NaN (so an infinity comes back as NaN).
//! A resumed sweep then aggregates exactly what an uninterrupted one does.

use serde::de::{
    self, DeserializeOwned, DeserializeSeed, EnumAccess, Error as _, IntoDeserializer, MapAccess,
    SeqAccess, VariantAccess, Visitor,
};
use serde::Deserializer;
use serde_json::Error;

/// Parses `bytes` as JSON and deserializes a `T` from it exactly.
pub fn from_slice<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, Error> {
    let mut p = Parser { b: bytes, i: 0 };
    let node = p.value(0)?;
    p.ws();
    if p.i != bytes.len() {
        return Err(p.err("trailing characters"));
    }
    T::deserialize(node)
}

/// A parsed JSON value; numbers keep their text.
enum Node {
    Null,
    Bool(bool),
    Num(String),
    Str(String),
    Arr(Vec<Node>),
    Obj(Vec<(String, Node)>),
}

struct Parser<'a> {
    b: &'a [u8],
    i: usize,
}

impl Parser<'_> {
    fn err(&self, what: &str) -> Error {
        Error::custom(format!("{what} at byte {}", self.i))
    }

    fn ws(&mut self) {
        while self
            .b
            .get(self.i)
            .is_some_and(|c| matches!(c, b' ' | b'\n' | b'\r' | b'\t'))
        {
            self.i += 1;
        }
    }

    fn peek(&self) -> Option<u8> {
        self.b.get(self.i).copied()
    }

    fn bump(&mut self) -> Option<u8> {
        let c = self.peek();
        self.i += 1;
        c
    }

    fn literal(&mut self, word: &str, node: Node) -> Result<Node, Error> {
        if self.b[self.i..].starts_with(word.as_bytes()) {
            self.i += word.len();
            Ok(node)
        } else {
            Err(self.err("unexpected word"))
        }
    }

    fn value(&mut self, depth: usize) -> Result<Node, Error> {
        if depth > 512 {
            return Err(self.err("nested too deeply"));
        }
        self.ws();
        match self.peek() {
            None => Err(self.err("unexpected end")),
            Some(b'n') => self.literal("null", Node::Null),
            Some(b't') => self.literal("true", Node::Bool(true)),
            Some(b'f') => self.literal("false", Node::Bool(false)),
            Some(b'"') => Ok(Node::Str(self.string()?)),
            Some(b'-' | b'0'..=b'9') => self.number(),
            Some(b'[') => {
                self.i += 1;
                let mut items = Vec::new();
                self.ws();
                if self.peek() == Some(b']') {
                    self.i += 1;
                    return Ok(Node::Arr(items));
                }
                loop {
                    items.push(self.value(depth + 1)?);
                    self.ws();
                    match self.bump() {
                        Some(b',') => {}
                        Some(b']') => return Ok(Node::Arr(items)),
                        _ => return Err(self.err("expected `,` or `]`")),
                    }
                }
            }
            Some(b'{') => {
                self.i += 1;
                let mut entries = Vec::new();
                self.ws();
                if self.peek() == Some(b'}') {
                    self.i += 1;
                    return Ok(Node::Obj(entries));
                }
                loop {
                    self.ws();
                    if self.peek() != Some(b'"') {
                        return Err(self.err("expected a key"));
                    }
                    let key = self.string()?;
                    self.ws();
                    if self.bump() != Some(b':') {
                        return Err(self.err("expected `:`"));
                    }
                    entries.push((key, self.value(depth + 1)?));
                    self.ws();
                    match self.bump() {
                        Some(b',') => {}
                        Some(b'}') => return Ok(Node::Obj(entries)),
                        _ => return Err(self.err("expected `,` or `}`")),
                    }
                }
            }
            Some(_) => Err(self.err("unexpected character")),
        }
    }

    fn digits(&mut self) -> Result<(), Error> {
        let start = self.i;
        while self.peek().is_some_and(|c| c.is_ascii_digit()) {
            self.i += 1;
        }
        if self.i == start {
            return Err(self.err("expected a digit"));
        }
        Ok(())
    }

    fn number(&mut self) -> Result<Node, Error> {
        let start = self.i;
        if self.peek() == Some(b'-') {
            self.i += 1;
        }
        self.digits()?;
        if self.peek() == Some(b'.') {
            self.i += 1;
            self.digits()?;
        }
        if matches!(self.peek(), Some(b'e' | b'E')) {
            self.i += 1;
            if matches!(self.peek(), Some(b'+' | b'-')) {
                self.i += 1;
            }
            self.digits()?;
        }
        let text = std::str::from_utf8(&self.b[start..self.i]).map_err(|_| self.err("number"))?;
        Ok(Node::Num(text.to_string()))
    }

    fn hex4(&mut self) -> Result<u32, Error> {
        let h = self
            .b
            .get(self.i..self.i + 4)
            .and_then(|h| std::str::from_utf8(h).ok())
            .and_then(|h| u32::from_str_radix(h, 16).ok())
            .ok_or_else(|| self.err("bad \\u escape"))?;
        self.i += 4;
        Ok(h)
    }

    fn string(&mut self) -> Result<String, Error> {
        self.i += 1; // the opening quote
        let mut out: Vec<u8> = Vec::new();
        loop {
            match self.bump() {
                None => return Err(self.err("unterminated string")),
                Some(b'"') => break,
                Some(b'\\') => {
                    let c = match self.bump() {
                        Some(b'"') => '"',
                        Some(b'\\') => '\\',
                        Some(b'/') => '/',
                        Some(b'b') => '\u{8}',
                        Some(b'f') => '\u{c}',
                        Some(b'n') => '\n',
                        Some(b'r') => '\r',
                        Some(b't') => '\t',
                        Some(b'u') => {
                            let hi = self.hex4()?;
                            let code = if (0xD800..0xDC00).contains(&hi) {
                                if self.bump() != Some(b'\\') || self.bump() != Some(b'u') {
                                    return Err(self.err("lone surrogate"));
                                }
                                let lo = self.hex4()?;
                                if !(0xDC00..0xE000).contains(&lo) {
                                    return Err(self.err("lone surrogate"));
                                }
                                0x10000 + ((hi - 0xD800) << 10) + (lo - 0xDC00)
                            } else {
                                hi
                            };
                            char::from_u32(code).ok_or_else(|| self.err("bad \\u escape"))?
                        }
                        _ => return Err(self.err("bad escape")),
                    };
                    let mut buf = [0u8; 4];
                    out.extend_from_slice(c.encode_utf8(&mut buf).as_bytes());
                }
                Some(c) if c < 0x20 => return Err(self.err("control character in a string")),
                Some(c) => out.push(c),
            }
        }
        String::from_utf8(out).map_err(|_| self.err("invalid UTF-8"))
    }
}

fn float<F: std::str::FromStr>(text: &str) -> Result<F, Error> {
    text.parse()
        .map_err(|_| Error::custom(format!("bad number {text}")))
}

impl<'de> Deserializer<'de> for Node {
    type Error = Error;

    fn deserialize_any<V: Visitor<'de>>(self, v: V) -> Result<V::Value, Error> {
        match self {
            Node::Null => v.visit_unit(),
            Node::Bool(b) => v.visit_bool(b),
            Node::Num(t) => {
                if t.contains(['.', 'e', 'E']) {
                    v.visit_f64(float(&t)?)
                } else if let Ok(u) = t.parse::<u64>() {
                    v.visit_u64(u)
                } else if let Ok(i) = t.parse::<i64>() {
                    v.visit_i64(i)
                } else if let Ok(u) = t.parse::<u128>() {
                    v.visit_u128(u)
                } else if let Ok(i) = t.parse::<i128>() {
                    v.visit_i128(i)
                } else {
                    v.visit_f64(float(&t)?)
                }
            }
            Node::Str(s) => v.visit_string(s),
            Node::Arr(a) => v.visit_seq(Seq(a.into_iter())),
            Node::Obj(m) => v.visit_map(Map {
                it: m.into_iter(),
                value: None,
            }),
        }
    }

    fn deserialize_f64<V: Visitor<'de>>(self, v: V) -> Result<V::Value, Error> {
        match self {
            Node::Null => v.visit_f64(f64::NAN),
            Node::Num(t) => v.visit_f64(float(&t)?),
            other => other.deserialize_any(v),
        }
    }

    fn deserialize_f32<V: Visitor<'de>>(self, v: V) -> Result<V::Value, Error> {
        match self {
            Node::Null => v.visit_f32(f32::NAN),
            Node::Num(t) => v.visit_f32(float(&t)?),
            other => other.deserialize_any(v),
        }
    }

    fn deserialize_option<V: Visitor<'de>>(self, v: V) -> Result<V::Value, Error> {
        match self {
            Node::Null => v.visit_none(),
            other => v.visit_some(other),
        }
    }

    fn deserialize_newtype_struct<V: Visitor<'de>>(
        self,
        _name: &'static str,
        v: V,
    ) -> Result<V::Value, Error> {
        v.visit_newtype_struct(self)
    }

    fn deserialize_enum<V: Visitor<'de>>(
        self,
        _name: &'static str,
        _variants: &'static [&'static str],
        v: V,
    ) -> Result<V::Value, Error> {
        match self {
            Node::Str(s) => v.visit_enum(s.into_deserializer()),
            Node::Obj(mut m) if m.len() == 1 => {
                let (variant, value) = m.remove(0);
                v.visit_enum(Enum { variant, value })
            }
            _ => Err(Error::custom(
                "expected an enum (a string or a one-entry object)",
            )),
        }
    }

    serde::forward_to_deserialize_any! {
        bool i8 i16 i32 i64 i128 u8 u16 u32 u64 u128 char str string bytes byte_buf
        unit unit_struct seq tuple tuple_struct map struct identifier ignored_any
    }
}

struct Seq(std::vec::IntoIter<Node>);

impl<'de> SeqAccess<'de> for Seq {
    type Error = Error;

    fn next_element_seed<S: DeserializeSeed<'de>>(
        &mut self,
        seed: S,
    ) -> Result<Option<S::Value>, Error> {
        self.0.next().map(|n| seed.deserialize(n)).transpose()
    }

    fn size_hint(&self) -> Option<usize> {
        Some(self.0.len())
    }
}

struct Map {
    it: std::vec::IntoIter<(String, Node)>,
    value: Option<Node>,
}

impl<'de> MapAccess<'de> for Map {
    type Error = Error;

    fn next_key_seed<K: DeserializeSeed<'de>>(
        &mut self,
        seed: K,
    ) -> Result<Option<K::Value>, Error> {
        match self.it.next() {
            Some((k, v)) => {
                self.value = Some(v);
                seed.deserialize(Key(k)).map(Some)
            }
            None => Ok(None),
        }
    }

    fn next_value_seed<S: DeserializeSeed<'de>>(&mut self, seed: S) -> Result<S::Value, Error> {
        let v = self
            .value
            .take()
            .ok_or_else(|| Error::custom("a map value without its key"))?;
        seed.deserialize(v)
    }
}

/// A map key: a string, or a number written as one (serde_json writes integer
/// keys of maps as strings).
struct Key(String);

macro_rules! key_numbers {
    ($($method:ident $visit:ident $t:ty),*) => {$(
        fn $method<V: Visitor<'de>>(self, v: V) -> Result<V::Value, Error> {
            let n: $t = self.0.parse().map_err(|_| Error::custom(format!("bad key {}", self.0)))?;
            v.$visit(n)
        }
    )*};
}

impl<'de> Deserializer<'de> for Key {
    type Error = Error;

    fn deserialize_any<V: Visitor<'de>>(self, v: V) -> Result<V::Value, Error> {
        v.visit_string(self.0)
    }

    key_numbers!(
        deserialize_u8 visit_u8 u8, deserialize_u16 visit_u16 u16, deserialize_u32 visit_u32 u32,
        deserialize_u64 visit_u64 u64, deserialize_i8 visit_i8 i8, deserialize_i16 visit_i16 i16,
        deserialize_i32 visit_i32 i32, deserialize_i64 visit_i64 i64
    );

    fn deserialize_newtype_struct<V: Visitor<'de>>(
        self,
        _name: &'static str,
        v: V,
    ) -> Result<V::Value, Error> {
        v.visit_newtype_struct(self)
    }

    fn deserialize_enum<V: Visitor<'de>>(
        self,
        _name: &'static str,
        _variants: &'static [&'static str],
        v: V,
    ) -> Result<V::Value, Error> {
        v.visit_enum(self.0.into_deserializer())
    }

    serde::forward_to_deserialize_any! {
        bool i128 u128 f32 f64 char str string bytes byte_buf option
        unit unit_struct seq tuple tuple_struct map struct identifier ignored_any
    }
}

struct Enum {
    variant: String,
    value: Node,
}

impl<'de> EnumAccess<'de> for Enum {
    type Error = Error;
    type Variant = Node;

    fn variant_seed<S: DeserializeSeed<'de>>(self, seed: S) -> Result<(S::Value, Node), Error> {
        let v = seed.deserialize(de::value::StringDeserializer::<Error>::new(self.variant))?;
        Ok((v, self.value))
    }
}

impl<'de> VariantAccess<'de> for Node {
    type Error = Error;

    fn unit_variant(self) -> Result<(), Error> {
        match self {
            Node::Null => Ok(()),
            _ => Err(Error::custom("expected a unit variant")),
        }
    }

    fn newtype_variant_seed<S: DeserializeSeed<'de>>(self, seed: S) -> Result<S::Value, Error> {
        seed.deserialize(self)
    }

    fn tuple_variant<V: Visitor<'de>>(self, _len: usize, v: V) -> Result<V::Value, Error> {
        self.deserialize_any(v)
    }

    fn struct_variant<V: Visitor<'de>>(
        self,
        _fields: &'static [&'static str],
        v: V,
    ) -> Result<V::Value, Error> {
        self.deserialize_any(v)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use serde::{Deserialize, Serialize};
    use std::collections::BTreeMap;

    #[derive(Serialize, Deserialize, Debug, PartialEq)]
    enum Kind {
        A,
        B(u32),
        C { x: f64 },
        D(i8, String),
    }

    #[derive(Serialize, Deserialize, Debug)]
    struct Cell {
        x: f64,
        pairs: Vec<(f64, f64)>,
        fixed: [f64; 2],
        maybe: Option<f64>,
        none: Option<f64>,
        kinds: Vec<Kind>,
        name: String,
        n: u64,
        neg: i64,
        big: u128,
        by_seed: BTreeMap<u64, Vec<f32>>,
        unit: (),
    }

    #[test]
    fn cells_come_back_as_written_and_nan_as_nan() {
        let c = Cell {
            x: f64::NAN,
            pairs: vec![(1.5, f64::INFINITY), (-0.1, 2.0)],
            fixed: [0.1 + 0.2, -3.0e-300],
            maybe: Some(0.25),
            none: None,
            kinds: vec![
                Kind::A,
                Kind::B(7),
                Kind::C { x: 1e22 },
                Kind::D(-3, "é\"\n\u{1F600}".into()),
            ],
            name: "a/b\\c\u{1}".into(),
            n: u64::MAX,
            neg: i64::MIN,
            big: u128::MAX,
            by_seed: [(3, vec![f32::NAN, 1.0])].into_iter().collect(),
            unit: (),
        };
        let bytes = serde_json::to_vec_pretty(&c).unwrap();
        let back: Cell = from_slice(&bytes).unwrap();
        assert!(back.x.is_nan());
        assert_eq!(back.pairs[0].0, 1.5);
        assert!(back.pairs[0].1.is_nan());
        assert_eq!(back.pairs[1], (-0.1, 2.0));
        assert_eq!(back.fixed, c.fixed);
        assert_eq!((back.maybe, back.none), (Some(0.25), None));
        assert_eq!(back.kinds, c.kinds);
        assert_eq!(back.name, c.name);
        assert_eq!(
            (back.n, back.neg, back.big),
            (u64::MAX, i64::MIN, u128::MAX)
        );
        assert!(back.by_seed[&3][0].is_nan() && back.by_seed[&3][1] == 1.0);
        // A missing field, a truncated file and trailing bytes are errors.
        assert!(from_slice::<Cell>(b"{\"x\": 1.0}").is_err());
        assert!(from_slice::<Cell>(&bytes[..bytes.len() - 2]).is_err());
        assert!(from_slice::<Vec<f64>>(b"[1.0] x").is_err());
    }

    #[test]
    fn every_float_round_trips_bit_for_bit() {
        // Without float_roundtrip, serde_json's reader misses some of these by one ulp.
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let xs: Vec<f64> = (0..20_000)
            .map(|i| match i % 3 {
                0 => rng.random::<f64>() * 1e-2,
                1 => f64::from_bits(rng.random::<u64>() >> 2),
                _ => rng.random::<f64>() * 1e6 - 5e5,
            })
            .chain([
                0.006139660754532848,
                f64::MIN_POSITIVE,
                5e-324,
                f64::MAX,
                -0.0,
            ])
            .filter(|x| x.is_finite())
            .collect();
        let back: Vec<f64> = from_slice(&serde_json::to_vec(&xs).unwrap()).unwrap();
        assert_eq!(back.len(), xs.len());
        for (a, b) in xs.iter().zip(&back) {
            assert_eq!(a.to_bits(), b.to_bits(), "{a:e}");
        }
    }
}
