//! The session token: every HTTP request and the WebSocket upgrade carry it,
//! as `?token=TOKEN` in the URL (what the page the server prints opens with,
//! as Jupyter does) or as an `Authorization: Bearer TOKEN` header. Tokens are
//! compared in constant time so the comparison's duration says nothing about
//! how much of a guess was right.

use std::fmt;

/// Bytes of randomness in a generated token (hex-encoded: twice as many
/// characters).
pub const TOKEN_BYTES: usize = 24;

/// A server's access token.
#[derive(Clone, PartialEq, Eq)]
pub struct Token(String);

impl fmt::Debug for Token {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        // Logs must not leak it.
        f.write_str("Token(…)")
    }
}

/// Why a token was refused.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
#[non_exhaustive]
pub enum TokenError {
    /// Too short to resist guessing, too long, or not URL-safe.
    #[error("--token: {0}")]
    Weak(String),
    /// The operating system's random source failed.
    #[error("no random source for a token: {0}")]
    Random(String),
}

impl Token {
    /// A random token: [`TOKEN_BYTES`] bytes from the operating system,
    /// hex-encoded.
    pub fn random() -> Result<Self, TokenError> {
        let mut b = [0u8; TOKEN_BYTES];
        getrandom::fill(&mut b).map_err(|e| TokenError::Random(e.to_string()))?;
        Ok(Token(b.iter().map(|x| format!("{x:02x}")).collect()))
    }

    /// A token the user chose: 16 to 256 characters of `A–Z a–z 0–9 - _ .
    /// ~` (safe in a URL without escaping).
    pub fn new(text: &str) -> Result<Self, TokenError> {
        if text.len() < 16 || text.len() > 256 {
            return Err(TokenError::Weak(format!("use 16 to 256 characters, not {}", text.len())));
        }
        if !text.bytes().all(|c| c.is_ascii_alphanumeric() || b"-_.~".contains(&c)) {
            return Err(TokenError::Weak("use only A-Z, a-z, 0-9 and - _ . ~".into()));
        }
        Ok(Token(text.to_string()))
    }

    /// The token's text (for the URL the server prints).
    pub fn as_str(&self) -> &str {
        &self.0
    }

    /// Whether `given` is this token, in time independent of where they
    /// differ.
    pub fn matches(&self, given: &str) -> bool {
        constant_time_eq(self.0.as_bytes(), given.as_bytes())
    }

    /// Whether a request carries this token: `query` is the URL's query
    /// string (without `?`), `authorization` the `Authorization` header.
    pub fn admits(&self, query: Option<&str>, authorization: Option<&str>) -> bool {
        let from_header = authorization.and_then(|h| h.strip_prefix("Bearer ")).map(str::trim);
        let from_query = query.and_then(token_from_query);
        // Both are checked when both are given: any wrong token is refused.
        match (from_query, from_header) {
            (None, None) => false,
            (q, h) => q.is_none_or(|t| self.matches(&t)) && h.is_none_or(|t| self.matches(t)),
        }
    }
}

/// Equality of two byte strings whose time depends only on their lengths.
pub fn constant_time_eq(a: &[u8], b: &[u8]) -> bool {
    if a.len() != b.len() {
        return false;
    }
    let diff = a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y));
    std::hint::black_box(diff) == 0
}

/// The `token` parameter of a URL query string, percent-decoded.
pub fn token_from_query(query: &str) -> Option<String> {
    query.split('&').find_map(|kv| kv.strip_prefix("token=")).map(percent_decode)
}

fn percent_decode(s: &str) -> String {
    let b = s.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        let hex = |c: u8| (c as char).to_digit(16);
        match b[i] {
            b'%' if i + 2 < b.len() => match (hex(b[i + 1]), hex(b[i + 2])) {
                (Some(h), Some(l)) => {
                    out.push((h * 16 + l) as u8);
                    i += 3;
                    continue;
                }
                _ => out.push(b'%'),
            },
            b'+' => out.push(b' '),
            c => out.push(c),
        }
        i += 1;
    }
    String::from_utf8_lossy(&out).into_owned()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn random_tokens_are_long_distinct_and_url_safe() {
        let (a, b) = (Token::random().unwrap(), Token::random().unwrap());
        assert_ne!(a, b);
        assert_eq!(a.as_str().len(), 2 * TOKEN_BYTES);
        assert!(Token::new(a.as_str()).is_ok(), "a generated token passes the user-token rules");
        assert_eq!(format!("{a:?}"), "Token(…)", "Debug must not print the token");
    }

    #[test]
    fn weak_or_unsafe_user_tokens_are_refused() {
        assert!(Token::new("short").is_err());
        assert!(Token::new("has spaces in it, sixteen+").is_err());
        assert!(Token::new(&"a".repeat(257)).is_err());
        assert!(Token::new("0123456789abcdef").is_ok());
    }

    #[test]
    fn requests_need_the_right_token_in_the_query_or_the_header() {
        let t = Token::new("0123456789abcdef").unwrap();
        assert!(t.admits(Some("token=0123456789abcdef"), None));
        assert!(t.admits(Some("x=1&token=0123456789abcdef&y=2"), None));
        assert!(t.admits(None, Some("Bearer 0123456789abcdef")));
        assert!(!t.admits(None, None), "no token");
        assert!(!t.admits(Some("token=0123456789abcdeg"), None), "one character off");
        assert!(!t.admits(Some("token=0123456789abcde"), None), "a prefix");
        assert!(!t.admits(None, Some("Basic 0123456789abcdef")), "another scheme");
        assert!(!t.admits(Some("token=0123456789abcdef"), Some("Bearer wrong-wrong-wrong")), "one of two wrong");
        // Percent-encoding decodes.
        assert_eq!(token_from_query("token=a%2Db%7Ec").as_deref(), Some("a-b~c"));
        assert_eq!(token_from_query("token=bad%zz").as_deref(), Some("bad%zz"));
    }

    #[test]
    fn equality_needs_every_byte() {
        assert!(constant_time_eq(b"abc", b"abc"));
        assert!(!constant_time_eq(b"abc", b"abd"));
        assert!(!constant_time_eq(b"abc", b"ab"));
        assert!(constant_time_eq(b"", b""));
    }
}
