//! Variable keys.
//!
//! A [`Key`] names one variable of a problem. It is a plain `u64`; [`Key::symbol`] packs a
//! character and an index as GTSAM's `Symbol` does (`chr << 56 | index`), so `x12` and `l12` are
//! different keys. Files such as g2o use their vertex ids directly as keys.

use serde::{Deserialize, Serialize};
use std::fmt;

/// Identifier of one variable.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(transparent)]
pub struct Key(pub u64);

const INDEX_BITS: u32 = 56;
const INDEX_MASK: u64 = (1u64 << INDEX_BITS) - 1;

impl Key {
    /// A key made of a symbol character (`'x'`, `'l'`, ...) and an index below 2^56 (a `const fn`,
    /// so well-known keys can be constants).
    pub const fn symbol(chr: char, index: u64) -> Key {
        debug_assert!(chr.is_ascii(), "key symbols are ASCII characters");
        Key(((chr as u64 & 0xff) << INDEX_BITS) | (index & INDEX_MASK))
    }

    /// The symbol character, if this key was made by [`Key::symbol`] with a printable character.
    pub fn chr(self) -> Option<char> {
        let c = (self.0 >> INDEX_BITS) as u8;
        c.is_ascii_graphic().then_some(c as char)
    }

    /// The index part of the key (the whole value for plain numeric keys).
    pub fn index(self) -> u64 {
        match self.chr() {
            Some(_) => self.0 & INDEX_MASK,
            None => self.0,
        }
    }
}

impl fmt::Display for Key {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.chr() {
            Some(c) => write!(f, "{c}{}", self.index()),
            None => write!(f, "{}", self.0),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn symbol_round_trip_and_display() {
        let k = Key::symbol('x', 12);
        assert_eq!(k.chr(), Some('x'));
        assert_eq!(k.index(), 12);
        assert_eq!(k.to_string(), "x12");
        assert_ne!(k, Key::symbol('l', 12));
        assert_eq!(Key(7).to_string(), "7");
        assert_eq!(Key(7).chr(), None);
    }
}
