//! ALFRED's tokenization, reproduced for comparability (alfred-facts.md §8).

#[derive(Clone, Copy, PartialEq, Eq)]
enum CharClass {
    Letter,
    Digit,
    Space,
    Punct,
}

fn class_of(c: char) -> CharClass {
    if c.is_whitespace() {
        CharClass::Space
    } else if c.is_alphabetic() {
        CharClass::Letter
    } else if c.is_numeric() {
        CharClass::Digit
    } else {
        CharClass::Punct
    }
}

/// Lower-cases and splits at every change of character class: runs of letters and runs of
/// digits are tokens, each punctuation mark is its own token, whitespace separates.
///
/// `don't` gives `don ' t`, `2nd` gives `2 nd`, `counter-top` gives `counter - top`. Non-ASCII
/// letters stay inside words. There is no stemming.
pub fn tokenize(text: &str) -> Vec<String> {
    let mut tokens = Vec::new();
    let mut current = String::new();
    let mut current_class = CharClass::Space;
    for c in text.chars().flat_map(char::to_lowercase) {
        let class = class_of(c);
        let boundary = class != current_class || class == CharClass::Punct;
        if boundary && !current.is_empty() {
            tokens.push(std::mem::take(&mut current));
        }
        if class != CharClass::Space {
            current.push(c);
        }
        current_class = class;
    }
    if !current.is_empty() {
        tokens.push(current);
    }
    tokens
}
