//! A minimal JSON writer: the render statistics ([`crate::render::Stats`])
//! and the CLI's `--json` and `--stats` outputs; and a reader of flat
//! objects (strings, numbers, booleans), for the sidecars imp writes.

use std::fmt;

/// A JSON value.
#[derive(Clone, Debug, PartialEq)]
pub enum Json {
    /// `null`
    Null,
    /// `true` / `false`
    Bool(bool),
    /// A number (non-finite numbers are written as `null`).
    Num(f64),
    /// A string.
    Str(String),
    /// An array.
    Arr(Vec<Json>),
    /// An object, keys in order.
    Obj(Vec<(String, Json)>),
}

impl Json {
    /// An object from pairs.
    pub fn obj<K: Into<String>>(pairs: impl IntoIterator<Item = (K, Json)>) -> Json {
        Json::Obj(pairs.into_iter().map(|(k, v)| (k.into(), v)).collect())
    }

    /// A number, or null when absent.
    pub fn opt(v: Option<f64>) -> Json {
        v.map_or(Json::Null, Json::Num)
    }

    /// An array of numbers.
    pub fn nums(v: &[f64]) -> Json {
        Json::Arr(v.iter().map(|&x| Json::Num(x)).collect())
    }

    /// Sets `key` of an object to `value`, in place if it is there, else at
    /// the end (nothing for other values).
    pub fn set(&mut self, key: &str, value: Json) {
        if let Json::Obj(pairs) = self {
            match pairs.iter_mut().find(|(k, _)| k == key) {
                Some((_, v)) => *v = value,
                None => pairs.push((key.to_string(), value)),
            }
        }
    }
}

impl Json {
    /// Reads a flat object, `{"key": value, ...}` with string, number,
    /// boolean or null values; `None` for anything else.
    pub fn parse_flat(text: &str) -> Option<Json> {
        let mut r = Reader { rest: text.trim() };
        r.eat('{')?;
        let mut pairs = Vec::new();
        if !r.eat_if('}') {
            loop {
                let key = r.string()?;
                r.eat(':')?;
                pairs.push((key, r.scalar()?));
                if r.eat_if('}') {
                    break;
                }
                r.eat(',')?;
            }
        }
        r.rest.trim().is_empty().then_some(Json::Obj(pairs))
    }

    /// The value of `key` in an object.
    pub fn get(&self, key: &str) -> Option<&Json> {
        match self {
            Json::Obj(pairs) => pairs.iter().find(|(k, _)| k == key).map(|(_, v)| v),
            _ => None,
        }
    }
}

/// The text left to read of [`Json::parse_flat`].
struct Reader<'a> {
    rest: &'a str,
}

impl Reader<'_> {
    fn eat_if(&mut self, c: char) -> bool {
        self.rest = self.rest.trim_start();
        match self.rest.strip_prefix(c) {
            Some(r) => {
                self.rest = r;
                true
            }
            None => false,
        }
    }

    fn eat(&mut self, c: char) -> Option<()> {
        self.eat_if(c).then_some(())
    }

    fn string(&mut self) -> Option<String> {
        self.eat('"')?;
        let mut out = String::new();
        let mut chars = self.rest.char_indices();
        while let Some((i, c)) = chars.next() {
            match c {
                '"' => {
                    self.rest = &self.rest[i + 1..];
                    return Some(out);
                }
                '\\' => out.push(match chars.next()?.1 {
                    'n' => '\n',
                    't' => '\t',
                    'r' => '\r',
                    'u' => {
                        let hex: String = (0..4).map(|_| chars.next().map(|(_, h)| h)).collect::<Option<_>>()?;
                        char::from_u32(u32::from_str_radix(&hex, 16).ok()?)?
                    }
                    other => other,
                }),
                c => out.push(c),
            }
        }
        None
    }

    fn scalar(&mut self) -> Option<Json> {
        self.rest = self.rest.trim_start();
        if self.rest.starts_with('"') {
            return self.string().map(Json::Str);
        }
        let end = self.rest.find([',', '}']).unwrap_or(self.rest.len());
        let (word, rest) = self.rest.split_at(end);
        self.rest = rest;
        match word.trim() {
            "true" => Some(Json::Bool(true)),
            "false" => Some(Json::Bool(false)),
            "null" => Some(Json::Null),
            number => number.parse::<f64>().ok().filter(|v| v.is_finite()).map(Json::Num),
        }
    }
}

impl fmt::Display for Json {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Json::Null => write!(f, "null"),
            Json::Bool(b) => write!(f, "{b}"),
            Json::Num(x) if x.is_finite() => write!(f, "{}", Number(*x)),
            Json::Num(_) => write!(f, "null"),
            Json::Str(s) => {
                write!(f, "\"")?;
                for c in s.chars() {
                    match c {
                        '"' => write!(f, "\\\"")?,
                        '\\' => write!(f, "\\\\")?,
                        '\n' => write!(f, "\\n")?,
                        c if (c as u32) < 0x20 => write!(f, "\\u{:04x}", c as u32)?,
                        c => write!(f, "{c}")?,
                    }
                }
                write!(f, "\"")
            }
            Json::Arr(items) => {
                write!(f, "[")?;
                for (i, v) in items.iter().enumerate() {
                    if i > 0 {
                        write!(f, ", ")?;
                    }
                    write!(f, "{v}")?;
                }
                write!(f, "]")
            }
            Json::Obj(pairs) => {
                write!(f, "{{")?;
                for (i, (k, v)) in pairs.iter().enumerate() {
                    if i > 0 {
                        write!(f, ", ")?;
                    }
                    write!(f, "{}: {v}", Json::Str(k.clone()))?;
                }
                write!(f, "}}")
            }
        }
    }
}

/// A number written as the shortest text that reads back as it: plain
/// digits for magnitudes from 1e-5 up to 1e16, beyond them with an
/// exponent (plain `{}` writes 1e-300 with 300 digits).
pub struct Number(pub f64);

impl fmt::Display for Number {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let v = self.0;
        if v == 0.0 || !v.is_finite() || (1e-5..1e16).contains(&v.abs()) {
            write!(f, "{v}")
        } else {
            write!(f, "{v:e}")
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flat_objects_read_back_what_is_written() {
        let j = Json::obj([
            ("name", Json::Str("a \"b\"\\ c\n\u{1}é".into())),
            ("n", Json::Num(-1.5e-7)),
            ("whole", Json::Num(4096.0)),
            ("yes", Json::Bool(true)),
            ("none", Json::Null),
        ]);
        assert_eq!(Json::parse_flat(&j.to_string()), Some(j.clone()));
        assert_eq!(j.get("whole"), Some(&Json::Num(4096.0)));
        assert_eq!(Json::parse_flat(" {} "), Some(Json::Obj(vec![])));
        for bad in [
            "",
            "{",
            "{\"a\": }",
            "{\"a\": 1,}",
            "{\"a\": [1]}",
            "{\"a\": 1} x",
            "{a: 1}",
            "{\"a\": nan}",
        ] {
            assert_eq!(Json::parse_flat(bad), None, "{bad}");
        }
    }

    #[test]
    fn writes_valid_json() {
        let j = Json::obj([
            ("a", Json::Num(1.5)),
            ("b", Json::Null),
            ("c", Json::Str("q\"\n".into())),
            ("d", Json::nums(&[1.0, f64::NAN])),
            ("e", Json::Bool(true)),
        ]);
        assert_eq!(
            j.to_string(),
            r#"{"a": 1.5, "b": null, "c": "q\"\n", "d": [1, null], "e": true}"#
        );
        let mut k = Json::obj([("a", Json::Num(1.0))]);
        k.set("a", Json::Null);
        k.set("z", Json::Bool(false));
        assert_eq!(k.to_string(), r#"{"a": null, "z": false}"#);
    }

    #[test]
    fn numbers_are_short_and_read_back() {
        for (v, text) in [
            (1e-300, "1e-300"),
            (-2.5e200, "-2.5e200"),
            (0.1, "0.1"),
            (1e-5, "0.00001"),
            (3.0, "3"),
        ] {
            assert_eq!(Number(v).to_string(), text);
            assert_eq!(text.parse::<f64>().unwrap(), v);
        }
        let v = 0.1 + 0.2;
        assert_eq!(Number(v).to_string().parse::<f64>().unwrap(), v);
    }
}
