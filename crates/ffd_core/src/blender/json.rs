//! The little JSON that `.ffd.json` files need, read without a dependency (this crate
//! depends on glam alone): values, and typed accessors that name the field that is
//! missing or of the wrong type.

use crate::FfdError;

/// A JSON value. Objects keep their members in file order.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Json {
    Null,
    Bool(bool),
    Number(f64),
    String(String),
    Array(Vec<Json>),
    Object(Vec<(String, Json)>),
}

fn bad(problem: impl Into<String>) -> FfdError {
    FfdError::BlenderScene {
        problem: problem.into(),
    }
}

impl Json {
    /// Parses a whole document.
    pub(crate) fn parse(text: &str) -> Result<Self, FfdError> {
        let mut p = Parser {
            bytes: text.as_bytes(),
            at: 0,
        };
        let v = p.value(0)?;
        p.space();
        if p.at != p.bytes.len() {
            return Err(p.error("trailing characters"));
        }
        Ok(v)
    }

    /// Member `key` of an object (`None` if absent or null).
    pub(crate) fn get(&self, key: &str) -> Option<&Json> {
        match self {
            Self::Object(m) => m.iter().find(|(k, _)| k == key).map(|(_, v)| v),
            _ => None,
        }
        .filter(|v| **v != Json::Null)
    }

    pub(crate) fn field(&self, key: &str, context: &str) -> Result<&Json, FfdError> {
        self.get(key)
            .ok_or_else(|| bad(format!("{context}: missing \"{key}\"")))
    }

    pub(crate) fn number(&self, context: &str) -> Result<f64, FfdError> {
        match self {
            Self::Number(x) => Ok(*x),
            _ => Err(bad(format!("{context}: expected a number"))),
        }
    }

    pub(crate) fn boolean(&self, context: &str) -> Result<bool, FfdError> {
        match self {
            Self::Bool(b) => Ok(*b),
            _ => Err(bad(format!("{context}: expected true or false"))),
        }
    }

    pub(crate) fn string(&self, context: &str) -> Result<&str, FfdError> {
        match self {
            Self::String(s) => Ok(s),
            _ => Err(bad(format!("{context}: expected a string"))),
        }
    }

    pub(crate) fn array(&self, context: &str) -> Result<&[Json], FfdError> {
        match self {
            Self::Array(a) => Ok(a),
            _ => Err(bad(format!("{context}: expected an array"))),
        }
    }

    /// An array of exactly `N` numbers.
    pub(crate) fn numbers<const N: usize>(&self, context: &str) -> Result<[f64; N], FfdError> {
        let a = self.array(context)?;
        if a.len() != N {
            return Err(bad(format!(
                "{context}: expected {N} numbers, found {}",
                a.len()
            )));
        }
        let mut out = [0.0; N];
        for (o, v) in out.iter_mut().zip(a) {
            *o = v.number(context)?;
        }
        Ok(out)
    }
}

struct Parser<'a> {
    bytes: &'a [u8],
    at: usize,
}

/// Deeper nesting than any `.ffd.json` has is refused rather than overflowing the stack.
const MAX_DEPTH: usize = 64;

impl Parser<'_> {
    fn error(&self, what: &str) -> FfdError {
        bad(format!("JSON: {what} at byte {}", self.at))
    }

    fn space(&mut self) {
        while self.at < self.bytes.len() && self.bytes[self.at].is_ascii_whitespace() {
            self.at += 1;
        }
    }

    fn eat(&mut self, word: &str) -> bool {
        if self.bytes[self.at..].starts_with(word.as_bytes()) {
            self.at += word.len();
            true
        } else {
            false
        }
    }

    fn value(&mut self, depth: usize) -> Result<Json, FfdError> {
        if depth > MAX_DEPTH {
            return Err(self.error("nesting too deep"));
        }
        self.space();
        let Some(&c) = self.bytes.get(self.at) else {
            return Err(self.error("unexpected end"));
        };
        match c {
            b'{' => {
                self.at += 1;
                let mut members = Vec::new();
                self.space();
                if self.eat("}") {
                    return Ok(Json::Object(members));
                }
                loop {
                    self.space();
                    let key = self.string()?;
                    self.space();
                    if !self.eat(":") {
                        return Err(self.error("expected ':'"));
                    }
                    members.push((key, self.value(depth + 1)?));
                    self.space();
                    if self.eat("}") {
                        return Ok(Json::Object(members));
                    }
                    if !self.eat(",") {
                        return Err(self.error("expected ',' or '}'"));
                    }
                }
            }
            b'[' => {
                self.at += 1;
                let mut items = Vec::new();
                self.space();
                if self.eat("]") {
                    return Ok(Json::Array(items));
                }
                loop {
                    items.push(self.value(depth + 1)?);
                    self.space();
                    if self.eat("]") {
                        return Ok(Json::Array(items));
                    }
                    if !self.eat(",") {
                        return Err(self.error("expected ',' or ']'"));
                    }
                }
            }
            b'"' => Ok(Json::String(self.string()?)),
            b't' if self.eat("true") => Ok(Json::Bool(true)),
            b'f' if self.eat("false") => Ok(Json::Bool(false)),
            b'n' if self.eat("null") => Ok(Json::Null),
            _ => self.number(),
        }
    }

    fn number(&mut self) -> Result<Json, FfdError> {
        let start = self.at;
        while self.at < self.bytes.len()
            && matches!(
                self.bytes[self.at],
                b'0'..=b'9' | b'-' | b'+' | b'.' | b'e' | b'E'
            )
        {
            self.at += 1;
        }
        // Python writes NaN and Infinity for non-finite floats: read, then refused by
        // whoever checks the value.
        for word in ["NaN", "Infinity"] {
            if self.eat(word) {
                let sign = if self.bytes[start..self.at].starts_with(b"-") {
                    -1.0
                } else {
                    1.0
                };
                return Ok(Json::Number(if word == "NaN" {
                    f64::NAN
                } else {
                    sign * f64::INFINITY
                }));
            }
        }
        let text = std::str::from_utf8(&self.bytes[start..self.at]).unwrap_or("");
        text.parse::<f64>()
            .map(Json::Number)
            .map_err(|_| self.error("expected a value"))
    }

    fn string(&mut self) -> Result<String, FfdError> {
        if !self.eat("\"") {
            return Err(self.error("expected a string"));
        }
        let mut out = String::new();
        loop {
            let Some(&c) = self.bytes.get(self.at) else {
                return Err(self.error("unterminated string"));
            };
            self.at += 1;
            match c {
                b'"' => return Ok(out),
                b'\\' => {
                    let Some(&e) = self.bytes.get(self.at) else {
                        return Err(self.error("unterminated string"));
                    };
                    self.at += 1;
                    match e {
                        b'n' => out.push('\n'),
                        b't' => out.push('\t'),
                        b'r' => out.push('\r'),
                        b'b' => out.push('\u{8}'),
                        b'f' => out.push('\u{c}'),
                        b'u' => {
                            let unit = self.hex4()?;
                            let code = if (0xd800..0xdc00).contains(&unit) && self.eat("\\u") {
                                // A surrogate pair.
                                let low = self.hex4()?;
                                0x10000
                                    + ((unit - 0xd800) << 10)
                                    + (low.wrapping_sub(0xdc00) & 0x3ff)
                            } else {
                                unit
                            };
                            out.push(char::from_u32(code).unwrap_or('\u{fffd}'));
                        }
                        other => out.push(other as char),
                    }
                }
                _ => {
                    // Copy a UTF-8 run as it is.
                    let start = self.at - 1;
                    while self.at < self.bytes.len() && !matches!(self.bytes[self.at], b'"' | b'\\')
                    {
                        self.at += 1;
                    }
                    out.push_str(
                        std::str::from_utf8(&self.bytes[start..self.at])
                            .map_err(|_| self.error("invalid UTF-8"))?,
                    );
                }
            }
        }
    }

    fn hex4(&mut self) -> Result<u32, FfdError> {
        let digits = self
            .bytes
            .get(self.at..self.at + 4)
            .ok_or_else(|| self.error("short \\u escape"))?;
        let text = std::str::from_utf8(digits).map_err(|_| self.error("bad \\u escape"))?;
        let v = u32::from_str_radix(text, 16).map_err(|_| self.error("bad \\u escape"))?;
        self.at += 4;
        Ok(v)
    }
}

#[cfg(test)]
mod tests {
    use super::Json;

    #[test]
    fn parses_what_python_writes() {
        let v = Json::parse(
            r#"{"a": [1, -2.5e-3, true, null], "b": "x\"\u00e9\ud83d\ude00y", "c": {}}"#,
        )
        .unwrap();
        assert_eq!(
            v.get("a").unwrap(),
            &Json::Array(vec![
                Json::Number(1.0),
                Json::Number(-2.5e-3),
                Json::Bool(true),
                Json::Null
            ])
        );
        assert_eq!(v.get("b").unwrap().string("b").unwrap(), "x\"é😀y");
        assert_eq!(v.get("c"), Some(&Json::Object(vec![])));
        assert!(v.get("missing").is_none());
        assert!(Json::parse("[1, 2").is_err());
        assert!(Json::parse("[1] x").is_err());
        assert!(Json::parse(&"[".repeat(100)).is_err());
        assert!(Json::parse("NaN").unwrap().number("x").unwrap().is_nan());
    }
}
