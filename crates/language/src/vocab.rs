//! The word vocabulary: built from training text only, with an unknown token.

use std::collections::HashMap;
use std::path::Path;

use hacr_nn::checkpoint::{read_json, write_json, Vocabulary};
use hacr_nn::NnError;
use hacr_types::fnv1a_64;
use serde::{Deserialize, Serialize};

use crate::{tokenize, LanguageError};

/// Padding token, always index 0; its embedding is never read (padding is masked).
pub const PAD: &str = "<pad>";
/// Unknown-word token, always index 1.
pub const UNK: &str = "<unk>";
/// The index of [`UNK`].
pub(crate) const UNK_ID: u32 = 1;

/// A word vocabulary. Index 0 is [`PAD`], 1 is [`UNK`], then words by falling count (ties
/// broken alphabetically), so the same corpus always gives the same indices.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Vocab {
    tokens: Vec<String>,
    #[serde(skip)]
    index: HashMap<String, u32>,
}

impl Vocab {
    /// Builds a vocabulary from training texts, keeping words seen at least `min_count` times.
    pub fn build<'a>(texts: impl IntoIterator<Item = &'a str>, min_count: usize) -> Vocab {
        let mut counts: HashMap<String, usize> = HashMap::new();
        for text in texts {
            for token in tokenize(text) {
                *counts.entry(token).or_default() += 1;
            }
        }
        let mut words: Vec<(String, usize)> = counts
            .into_iter()
            .filter(|(_, n)| *n >= min_count.max(1))
            .collect();
        words.sort_by(|a, b| b.1.cmp(&a.1).then_with(|| a.0.cmp(&b.0)));
        let tokens = [PAD.to_string(), UNK.to_string()]
            .into_iter()
            .chain(words.into_iter().map(|w| w.0));
        Vocab::from_tokens(tokens.collect())
    }

    fn from_tokens(tokens: Vec<String>) -> Vocab {
        let index = tokens
            .iter()
            .enumerate()
            .map(|(i, t)| (t.clone(), i as u32))
            .collect();
        Vocab { tokens, index }
    }

    /// Number of entries, specials included.
    pub fn len(&self) -> usize {
        self.tokens.len()
    }

    /// True when only the specials are present.
    pub fn is_empty(&self) -> bool {
        self.tokens.len() <= 2
    }

    /// The index of a token, or [`UNK`]'s.
    pub fn id(&self, token: &str) -> u32 {
        self.index.get(token).copied().unwrap_or(UNK_ID)
    }

    /// Tokenizes and looks up a text.
    pub fn encode(&self, text: &str) -> Vec<u32> {
        tokenize(text).iter().map(|t| self.id(t)).collect()
    }

    /// The token of an index.
    pub fn token(&self, id: u32) -> Option<&str> {
        self.tokens.get(id as usize).map(String::as_str)
    }

    /// FNV-1a hash of the token list, as 16 hex digits; stored in checkpoint manifests.
    pub fn hash(&self) -> String {
        let joined = self.tokens.join("\n");
        format!("{:016x}", fnv1a_64(joined.as_bytes()))
    }

    /// Writes `vocab.json` (atomically: a temporary file, then a rename).
    pub fn save(&self, path: &Path) -> Result<(), LanguageError> {
        Ok(Vocabulary::write(self, path)?)
    }

    /// Reads `vocab.json`.
    pub fn load(path: &Path) -> Result<Vocab, LanguageError> {
        Ok(<Vocab as Vocabulary>::read(path)?)
    }
}

/// The vocabulary as hacr-nn's checkpoints keep it beside a model's weights.
impl Vocabulary for Vocab {
    fn entries(&self) -> usize {
        self.len()
    }

    fn content_hash(&self) -> String {
        self.hash()
    }

    fn write(&self, path: &Path) -> Result<(), NnError> {
        write_json(path, self)
    }

    fn read(path: &Path) -> Result<Vocab, NnError> {
        let vocab: Vocab = read_json(path)?;
        if vocab.tokens.first().map(String::as_str) != Some(PAD)
            || vocab.tokens.get(1).map(String::as_str) != Some(UNK)
        {
            return Err(NnError::BadVocabulary {
                path: path.to_path_buf(),
                message: format!("must start with {PAD:?} and {UNK:?}"),
            });
        }
        Ok(Vocab::from_tokens(vocab.tokens))
    }
}
