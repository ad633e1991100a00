//! Tokenizer and vocabulary.

use hacr_language::{tokenize, Vocab, PAD, UNK};

fn check(text: &str, expected: &[&str]) {
    assert_eq!(tokenize(text), expected, "tokenizing {text:?}");
}

#[test]
fn splits_punctuation_and_lowercases() {
    check("Pick up the Apple.", &["pick", "up", "the", "apple", "."]);
}

#[test]
fn splits_contractions_at_the_apostrophe() {
    check("don't", &["don", "'", "t"]);
}

#[test]
fn splits_digits_from_letters() {
    check("the 2nd drawer", &["the", "2", "nd", "drawer"]);
}

#[test]
fn splits_hyphens() {
    check("counter-top", &["counter", "-", "top"]);
}

#[test]
fn every_dot_is_a_token() {
    check("wait...", &["wait", ".", ".", "."]);
}

#[test]
fn collapses_whitespace() {
    check("  go\t\nleft  ", &["go", "left"]);
}

#[test]
fn keeps_non_ascii_letters_in_words() {
    check("Café crème", &["café", "crème"]);
}

#[test]
fn empty_text_has_no_tokens() {
    check("", &[]);
}

#[test]
fn vocab_has_pad_and_unk_first() {
    let vocab = Vocab::build(["a b b", "b c"], 1);
    assert_eq!(vocab.token(0), Some(PAD));
    assert_eq!(vocab.token(1), Some(UNK));
    // Most frequent first.
    assert_eq!(vocab.token(2), Some("b"));
    assert_eq!(vocab.encode("b zebra"), vec![2, 1]);
}

#[test]
fn vocab_min_count_sends_rare_words_to_unk() {
    let vocab = Vocab::build(["apple apple pear"], 2);
    assert_eq!(vocab.len(), 3);
    assert_eq!(vocab.encode("pear apple"), vec![1, 2]);
}

#[test]
fn vocab_round_trips_and_keeps_its_hash() {
    let dir = tempfile::tempdir().unwrap();
    let vocab = Vocab::build(["walk to the fridge", "open the fridge"], 1);
    let path = dir.path().join("vocab.json");
    vocab.save(&path).unwrap();
    let back = Vocab::load(&path).unwrap();
    assert_eq!(back.hash(), vocab.hash());
    assert_eq!(back.encode("open the door"), vocab.encode("open the door"));
    assert_ne!(Vocab::build(["other words"], 1).hash(), vocab.hash());
}

#[test]
fn vocab_without_specials_is_rejected() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("vocab.json");
    std::fs::write(&path, r#"{"tokens": ["apple", "<unk>"]}"#).unwrap();
    let err = Vocab::load(&path).unwrap_err().to_string();
    assert!(err.contains("vocab.json") && err.contains("<pad>"), "{err}");
}
